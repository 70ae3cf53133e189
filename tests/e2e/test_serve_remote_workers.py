"""``etamp serve --connect ROUTER``, the workers elsewhere: the service starts with none, says when it is
ready, never exits for want of workers, and drops a departed worker from /workers after the grace."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import httpx
import pytest

from services.bus.config import free_port
from tests.e2e.bus_support import processes, spawn, wait_until, worker_args

pytestmark = pytest.mark.timeout(240)
DEP = "t-remote"


def _url(log: Path, proc: subprocess.Popen[bytes]) -> str:
    found: list[str] = []

    def started() -> bool:
        assert proc.poll() is None, f"etamp serve exited with {proc.returncode}: {log.read_text()}"
        found[:] = [
            ln.split()[2] for ln in log.read_text().splitlines() if ln.startswith("etamp serve: http")
        ]
        return bool(found)

    wait_until(started, 90, "etamp serve to listen")
    return found[0]


def _get(url: str) -> httpx.Response | None:
    try:
        return httpx.get(url, timeout=5)
    except httpx.TransportError:
        return None


def test_serve_with_remote_workers_waits_for_them_reports_readiness_and_forgets_departed_ones(
    tmp_path: Path,
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log = tmp_path / "serve.log"
    with processes() as procs:
        procs.append(spawn(["router", "--listen", endpoint]))
        serve = spawn(
            ["serve", "--connect", endpoint, "--deployment", DEP, "--port", "0", "--data-dir", str(tmp_path)],
            log=log,
        )
        procs.append(serve)
        url = _url(log, serve)  # no --workers and no worker at all: it starts anyway
        ready = _get(url + "/health/ready")
        assert ready is not None and ready.status_code == 503, ready
        assert "waiting for workers" in log.read_text()

        worker = spawn(worker_args(endpoint, DEP, "remote-1", mode="client"))
        procs.append(worker)
        wait_until(
            lambda: (r := _get(url + "/health/ready")) is not None and r.status_code == 200, 90, "ready"
        )
        wait_until(lambda: "ready: 1 worker" in log.read_text(), 30, "the service to report readiness")
        rows = httpx.get(url + "/workers", timeout=5).json()["workers"]
        assert [(w["id"], w["alive"]) for w in rows] == [("remote-1", True)]

        os.killpg(worker.pid, signal.SIGKILL)
        worker.wait(10)
        # listed as gone for the grace, then dropped (it used to stay for five minutes)
        wait_until(
            lambda: not httpx.get(url + "/workers", timeout=5).json()["workers"], 90, "the departed worker"
        )
        assert serve.poll() is None, "the service never exits for want of workers"
