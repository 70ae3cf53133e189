"""The top-k planner's subprocesses (translator, ``downward`` search) die with the process that started
them: a ``kill -9`` of a coordinator in the middle of a search leaves nothing running for the rest of
the search's timeout. A chatty SymK search also dies of SIGPIPE at its next write, so the test starts a
quiet child (``sleep``) with the same setup the planner uses."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.timeout(60)

PARENT = (
    "import subprocess, sys\n"
    "from services.planner.skeletons.topk import _child_setup\n"
    "child = subprocess.Popen(['sleep', '120'], preexec_fn=_child_setup(int(sys.argv[1])))\n"
    "print(child.pid, flush=True)\n"
    "child.wait()\n"
)


@pytest.mark.parametrize("nice", [0, 5])
def test_kill_9_of_the_planning_process_ends_its_subprocess(nice: int) -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-c", PARENT, str(nice)],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        child = psutil.Process(int(proc.stdout.readline()))
        assert child.nice() == min(os.nice(0) + nice, 19)  # relative to the niceness we run at
        time.sleep(0.2)
        assert child.is_running() and child.status() != psutil.STATUS_ZOMBIE
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        _, alive = psutil.wait_procs([child], timeout=10)
        assert not alive, f"the subprocess {child.pid} outlived the process that started it"
    finally:  # the whole session, whatever happened: nothing outlives the test
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
