"""The process tree of ``etamp serve --workers N`` (real workers): SIGTERM and SIGINT stop all of it, a
``kill -9`` of the service leaves no worker behind, and a killed worker is replaced (and reaped)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import psutil
import pytest

from services.coordinator.local_workers import REPO

pytestmark = pytest.mark.timeout(180)
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]
# the targets are 10 s (all gone) and 5 s (replaced); on this shared 2-core machine the tests allow
# twice that, and `etamp bench lifecycle` measures the real figures
GONE_S = 20.0
REPLACED_S = 10.0


class Serve:
    def __init__(self, data_dir: Path, workers: int) -> None:
        env = {**os.environ, "PYTHONPATH": str(REPO), "RERUN_TELEMETRY": "false"}
        cmd = [
            *ETAMP,
            "serve",
            "--port",
            "0",
            "--workers",
            str(workers),
            "--data-dir",
            str(data_dir),
            "--log-level",
            "warning",
        ]
        self.proc = subprocess.Popen(
            cmd,
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            start_new_session=True,
        )
        line = self.proc.stdout.readline() if self.proc.stdout else ""
        assert line.startswith("etamp serve: http://"), line
        self.url = line.split()[2]
        self.client = httpx.Client(base_url=self.url, timeout=10)
        self.wait_workers(workers, 90)

    def health(self) -> dict:
        return self.client.get("/health").json()

    def wait_workers(self, n: int, timeout_s: float) -> float:
        t0 = time.monotonic()
        while self.health()["workers_live"] < n:
            assert time.monotonic() - t0 < timeout_s, f"{n} workers did not come up: {self.health()}"
            time.sleep(0.05)
        return time.monotonic() - t0

    def tree(self) -> list[psutil.Process]:
        root = psutil.Process(self.proc.pid)
        return [root, *root.children(recursive=True)]

    def workers(self) -> dict[str, psutil.Process]:
        out = {}
        for p in psutil.Process(self.proc.pid).children():
            with contextlib.suppress(psutil.Error):
                cmd = p.cmdline()
                if "worker" in cmd and "--id" in cmd:
                    out[cmd[cmd.index("--id") + 1]] = p
        return out

    def close(self) -> None:
        self.client.close()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)
        if self.proc.stdout:
            self.proc.stdout.close()


@pytest.fixture
def serve(tmp_path):
    started: list[Serve] = []

    def start(workers: int) -> Serve:
        s = Serve(tmp_path / f"data{len(started)}", workers)
        started.append(s)
        return s

    yield start
    for s in started:
        s.close()


def _gone_within(procs: list[psutil.Process], timeout_s: float) -> tuple[float, list[psutil.Process]]:
    t0 = time.monotonic()
    alive = list(procs)
    while alive and time.monotonic() - t0 < timeout_s:
        alive = [p for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
        time.sleep(0.05)
    return time.monotonic() - t0, alive


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 0), (signal.SIGINT, 130)])
def test_a_signal_stops_the_whole_tree_with_a_job_running(serve, sig, code):
    s = serve(4)
    tree = s.tree()
    assert len(s.workers()) == 4, [p.cmdline() for p in tree]
    job = s.client.post(
        "/jobs",
        json={
            "task": {"family": "transport", "bodies": 3, "seed": 2},
            "k": 20,
            "budget_s": 120,
            "stop": "budget",
        },
    ).json()["id"]
    deadline = time.monotonic() + 60
    while (s.client.get(f"/jobs/{job}").json()["progress"].get("evaluations") or 0) < 1:
        assert time.monotonic() < deadline, "the job never evaluated a stream"
        time.sleep(0.1)
    tree = s.tree()  # the job may have started planner subprocesses too
    s.proc.send_signal(sig)  # to the service alone, as docker stop and systemd do
    took, alive = _gone_within(tree, GONE_S)
    assert not alive, f"still running after {took:.1f} s: {[p.cmdline() for p in alive]}"
    assert s.proc.wait(5) == code


def test_kill_9_of_the_service_leaves_no_worker_behind(serve):
    s = serve(2)
    workers = list(s.workers().values())
    assert len(workers) == 2
    s.proc.kill()
    s.proc.wait(5)
    took, alive = _gone_within(workers, GONE_S)
    assert not alive, f"orphaned workers after {took:.1f} s: {[p.pid for p in alive]}"


def test_a_killed_worker_is_replaced_and_reaped_and_health_says_so(serve):
    s = serve(2)
    before = s.workers()
    victim_id = sorted(before)[1]
    victim = before[victim_id]
    victim.kill()
    t0 = time.monotonic()
    while True:
        now = s.workers().get(victim_id)
        if now is not None and now.pid != victim.pid:
            break
        assert time.monotonic() - t0 < REPLACED_S, "the killed worker was not started again"
        time.sleep(0.05)
    s.wait_workers(2, REPLACED_S)
    assert s.client.get("/health/ready").status_code == 200
    with pytest.raises(psutil.NoSuchProcess):  # reaped: no zombie left under the service
        psutil.Process(victim.pid).status()
