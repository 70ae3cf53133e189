"""/health says degraded (and /health/ready answers 503) while no worker is live; a recording is
"complete" only with its footer, and a killed service's partial recording is closed at the next start;
a job that stopped early succeeds with a warning, shown by the API and `etamp submit`."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from api.recordings import close_partial, is_complete, rerun_binary
from services.bus.config import free_port
from services.coordinator.pipeline_runner import make_runner
from tests.api.runner_support import ScriptedRunner
from tests.api.server_support import submit, wait_state
from tests.e2e.bus_support import processes, spawn, wait_until, worker_args


@pytest.mark.timeout(120)
def test_health_is_degraded_without_a_live_worker(make_service):
    router = f"tcp/127.0.0.1:{free_port()}"
    with processes() as procs:
        procs.append(spawn(["router", "--listen", router]))
        runner = make_runner(workers=0, connect=router, deployment="t-health")
        try:
            live = make_service(runner)
            health = live.client.get("/health")
            assert health.status_code == 200  # liveness: the service answers
            assert health.json()["status"] == "degraded" and health.json()["workers_live"] == 0
            assert "no live worker" in health.json()["problems"][0]
            assert live.client.get("/health/ready").status_code == 503
            procs.append(spawn(worker_args(router, "t-health", "hw", mode="client")))
            wait_until(lambda: live.client.get("/health/ready").status_code == 200, 60, "the worker to join")
            assert live.client.get("/health").json()["status"] == "ok"
            assert live.client.get("/health").json()["workers_live"] == 1
            procs[-1].send_signal(signal.SIGKILL)
            wait_until(lambda: live.client.get("/health/ready").status_code == 503, 30, "the loss to show")
        finally:
            runner.close()


def _write_recording(path: Path, how: str) -> None:
    """A real Rerun file, closed properly ('close') or cut off by a SIGKILL of its writer ('kill')."""
    code = (
        "import os, sys, rerun as rr\n"
        "rec = rr.RecordingStream('etamp', recording_id='r1'); rec.save(sys.argv[1])\n"
        "for i in range(100):\n"
        "    rec.set_time('plan', sequence=i); rec.log('a', rr.Points3D([[i, 0, 0]]))\n"
        "rec.flush()\n"
        "rec.disconnect() if sys.argv[2] == 'close' else os.kill(os.getpid(), 9)\n"
    )
    subprocess.run(
        [sys.executable, "-c", code, str(path), how],
        timeout=60,
        check=False,
        env={**os.environ, "RERUN_TELEMETRY": "false"},
    )
    assert path.stat().st_size > 100


def _verify(path: Path) -> bool:
    binary = rerun_binary()
    assert binary is not None
    return (
        subprocess.run([str(binary), "rrd", "verify", str(path)], capture_output=True, timeout=60).returncode
        == 0
    )


def test_footer_check_agrees_with_rerun_verify_and_close_repairs(tmp_path):
    whole, cut = tmp_path / "whole.rrd", tmp_path / "cut.rrd"
    _write_recording(whole, "close")
    _write_recording(cut, "kill")
    assert is_complete(whole) and _verify(whole)
    assert not is_complete(cut) and not _verify(cut)
    assert close_partial(cut)
    assert is_complete(cut) and _verify(cut)
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording at all")
    assert not close_partial(junk) and junk.read_bytes() == b"not a recording at all"  # left as it was


@pytest.mark.timeout(120)
def test_a_killed_services_recording_is_not_served_as_complete_and_is_closed_at_restart(
    make_service, data_dir
):
    # a job running when the service died: its recording has no footer
    first = ScriptedRunner(steps=2, step_s=0.01)
    first.hold = threading.Event()
    live = make_service(first)
    job_id = submit(live.client)
    wait_state(live.client, job_id, "running")
    recording = live.settings.recordings_path / f"{job_id}.rrd"
    _write_recording(recording, "kill")
    live.server.should_exit = True  # stop the HTTP side; the job stays 'running' in the store, like a crash
    live.thread.join(30)
    first.hold.set()

    second = make_service(ScriptedRunner(steps=1), on_restart="interrupt")
    assert wait_state(second.client, job_id, "failed")["reason"].startswith("interrupted")
    deadline = time.monotonic() + 30
    while second.client.get(f"/jobs/{job_id}/recording").headers["x-etamp-complete"] != "true":
        assert time.monotonic() < deadline, "the partial recording was never closed"
        time.sleep(0.1)
    assert _verify(recording)


def test_a_finished_job_with_an_unreadable_recording_says_incomplete(service):
    job_id = submit(service.client)
    wait_state(service.client, job_id, "succeeded")
    resp = service.client.get(f"/jobs/{job_id}/recording")
    assert resp.status_code == 200
    assert resp.headers["x-etamp-complete"] == "false"  # the scripted runner's bytes have no Rerun footer


def test_an_early_stop_is_a_success_with_a_warning(make_service, capsys):
    from services.cli import main

    live = make_service(ScriptedRunner(warn_seeds=frozenset({4})))
    job_id = submit(live.client, seed=4)
    job = wait_state(live.client, job_id, "succeeded")
    assert job["warning"] == "stopped early: the workers became unreachable"
    plain = wait_state(live.client, submit(live.client, seed=1), "succeeded")
    assert plain["warning"] is None
    assert main(["submit", "transport", "--search-seed", "4", "--url", live.url]) == 0
    assert "warning: stopped early: the workers became unreachable" in capsys.readouterr().out
