"""Jobs survive a restart of the service: finished ones keep their results, queued ones run in order,
and the one that was running is re-queued or marked interrupted (--on-restart)."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time

import httpx
import pytest

from services.jobs.store import INTERRUPTED_REASON
from tests.api.runner_support import ScriptedRunner
from tests.api.server_support import submit, wait_state


def _check_after_restart(live, runner, policy, done, running, queued):
    page = live.client.get("/jobs", params={"limit": 200}).json()
    assert {j["id"] for j in page["items"]} == {done, running, *queued}, "nothing lost"
    for job_id in queued:
        assert wait_state(live.client, job_id, "succeeded")["attempts"] == 1
    job = wait_state(live.client, running, {"succeeded", "failed"})
    if policy == "requeue":
        assert job["state"] == "succeeded" and job["attempts"] == 2
        assert runner.started == [running, *queued], "the re-queued job keeps its place"
    else:
        assert job["state"] == "failed" and job["reason"] == INTERRUPTED_REASON
        assert job["progress"].get("iterations", 0) >= 1, "its last saved progress is kept"
        assert runner.started == list(queued)
    assert live.client.get(f"/jobs/{done}/plan").status_code == 200, "results survive"


@pytest.mark.parametrize("policy", ["requeue", "interrupt"])
def test_graceful_restart_loses_nothing(make_service, policy):
    first = ScriptedRunner(steps=2, step_s=0.01)
    live = make_service(first, max_running=1)
    done = submit(live.client)
    wait_state(live.client, done, "succeeded")
    first.hold = threading.Event()
    running = submit(live.client)
    wait_state(live.client, running, "running")
    store = live.server.config.app.state.service.store
    deadline = time.monotonic() + 30
    while not store.get(running).progress.get("iterations"):  # its progress saved
        assert time.monotonic() < deadline, "the running job's progress was never saved"
        time.sleep(0.02)
    queued = [submit(live.client, seed=i) for i in (5, 6)]
    live.stop()
    assert first.cancelled == [running], "stopping asked the running job to stop"

    second = ScriptedRunner(steps=2, step_s=0.01)
    _check_after_restart(
        make_service(second, max_running=1, on_restart=policy), second, policy, done, running, queued
    )


def _wait_saved_progress(data_dir, job_id: str, timeout_s: float = 30) -> None:
    """Until the job's progress is in the SQLite file (read beside the service, as WAL allows)."""
    deadline = time.monotonic() + timeout_s
    while True:
        db = sqlite3.connect(f"file:{data_dir / 'jobs.sqlite3'}?mode=ro", uri=True, timeout=10)
        try:
            row = db.execute("SELECT progress FROM jobs WHERE id = ?", (job_id,)).fetchone()
        finally:
            db.close()
        if row and json.loads(row[0]).get("iterations"):
            return
        assert time.monotonic() < deadline, "the running job's progress was never saved"
        time.sleep(0.05)


def _serve_subprocess(data_dir, env_extra):
    env = {
        **os.environ,
        "ETAMP_TEST_STEPS": "100000",
        "ETAMP_TEST_STEP_S": "0.02",
        "ETAMP_PERSIST_INTERVAL_S": "0.05",
        **env_extra,
    }
    cmd = [
        sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())",
        "serve", "--port", "0", "--data-dir", str(data_dir), "--max-running", "1", "--log-level", "warning",
        "--runner-factory", "tests.api.runner_support:make_runner",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line.startswith("etamp serve: http://"), line + proc.stderr.read()
    url = line.split()[2]
    deadline = time.monotonic() + 20
    while True:
        try:
            if httpx.get(url + "/health", timeout=1).status_code == 200:
                return proc, url
        except httpx.TransportError:
            pass
        assert time.monotonic() < deadline and proc.poll() is None, "etamp serve did not come up"
        time.sleep(0.05)


@pytest.mark.parametrize("policy", ["requeue", "interrupt"])
def test_crash_restart_loses_nothing(make_service, data_dir, policy):
    proc, url = _serve_subprocess(data_dir, {"ETAMP_TEST_STEPS": "1"})
    try:
        with httpx.Client(base_url=url, timeout=10) as client:
            done = submit(client)
            wait_state(client, done, "succeeded")
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        proc, url = _serve_subprocess(data_dir, {})  # jobs now run "forever"
        with httpx.Client(base_url=url, timeout=10) as client:
            running = submit(client)
            job = wait_state(client, running, "running")
            deadline = time.monotonic() + 10
            while not client.get(f"/jobs/{running}").json()["progress"].get("iterations"):
                assert time.monotonic() < deadline
                time.sleep(0.05)
            _wait_saved_progress(data_dir, running)  # read from the file the killed service leaves
            queued = [submit(client, seed=i) for i in (5, 6)]
            assert job["attempts"] == 1
        proc.send_signal(signal.SIGKILL)  # no shutdown code runs
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        proc.stdout.close()
        proc.stderr.close()

    runner = ScriptedRunner(steps=2, step_s=0.01)
    _check_after_restart(
        make_service(runner, max_running=1, on_restart=policy), runner, policy, done, running, queued
    )


def test_second_service_on_the_same_data_dir_is_refused(service, data_dir):
    cmd = [
        sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())",
        "serve", "--port", "0", "--data-dir", str(data_dir),
        "--runner-factory", "tests.api.runner_support:make_runner",
    ]  # fmt: skip
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "in use by another running service" in result.stderr
    assert "Traceback" not in result.stderr
