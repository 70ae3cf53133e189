"""Helpers for the bus tests: real worker processes on a loopback Zenoh session, always cleaned up."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

from services.bus.config import BusConfig, free_port
from services.coordinator.local_workers import ETAMP

REPO = Path(__file__).resolve().parents[2]
SLEEP_SCENE = {"family": "sleep", "seed": 1}


def loopback_peer() -> BusConfig:
    return BusConfig(mode="peer", listen=(f"tcp/127.0.0.1:{free_port()}",), wait_for_connect=False)


def spawn(args: list[str], log: Path | None = None) -> subprocess.Popen[bytes]:
    """``etamp ARGS`` from the repository root, in its own process group."""
    out = open(log, "wb") if log else subprocess.DEVNULL  # noqa: SIM115
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [*ETAMP, *args], cwd=REPO, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True
    )
    if log:
        out.close()
    return proc


def worker_args(
    endpoint: str, deployment: str, wid: str, mode: str = "peer", concurrency: int = 1
) -> list[str]:
    return [
        "worker",
        "--connect",
        endpoint,
        "--mode",
        mode,
        "--deployment",
        deployment,
        "--id",
        wid,
        "--concurrency",
        str(concurrency),
        "--log-level",
        "WARNING",
    ]


def kill(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
    for p in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=5)


@contextlib.contextmanager
def processes() -> Iterator[list[subprocess.Popen[bytes]]]:
    procs: list[subprocess.Popen[bytes]] = []
    try:
        yield procs
    finally:
        kill(procs)


def wait_until(pred, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.02)
