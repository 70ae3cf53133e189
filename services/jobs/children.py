"""Stopping what a process started, when it stops: ``etamp serve`` and ``etamp coordinator`` end with it."""

from __future__ import annotations

import contextlib


def stop_children(timeout_s: float = 3.0) -> None:
    """Whatever this process started and still runs (a planner subprocess of a job that did not stop in
    time): SIGTERM, then SIGKILL. The local workers are gone already (runner.close)."""
    try:
        import psutil
    except ImportError:
        return
    children = psutil.Process().children(recursive=True)
    for child in children:
        with contextlib.suppress(psutil.Error):
            child.terminate()
    _, alive = psutil.wait_procs(children, timeout=timeout_s)
    for child in alive:
        with contextlib.suppress(psutil.Error):
            child.kill()
    if alive:
        psutil.wait_procs(alive, timeout=2.0)
