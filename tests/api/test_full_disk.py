"""A full disk under the job store (issue 24): the service keeps answering, says what is wrong, loses no
slot and no job, and goes on by itself once space is freed.

The store lives on a 64 MiB tmpfs this test mounts (root only; skipped where mounting is not permitted)
and always unmounts. Before the fix, POST /jobs answered 500, the job slot's thread died ("database or
disk is full" raised again in its own error handler), the running job stayed `running` forever, /health
said ok, and after space was freed new jobs stayed queued until a restart.
"""

from __future__ import annotations

import contextlib
import errno
import os
import subprocess
import threading
import time
from pathlib import Path

import pytest

from tests.api.runner_support import ScriptedRunner
from tests.api.server_support import submit, wait_state

pytestmark = pytest.mark.timeout(180)
JOB = {"task": {"family": "transport", "bodies": 2, "seed": 1}, "k": 5, "budget_s": 60}


@pytest.fixture
def tmpfs(tmp_path: Path):
    mount = tmp_path / "small-disk"
    mount.mkdir()
    try:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(mount)],
            capture_output=True,
            text=True,
            timeout=30,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"cannot mount a tmpfs here: {exc}")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip() or done.returncode}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True, timeout=30, check=False)


@pytest.fixture
def data_dir(tmpfs: Path) -> Path:  # the services of make_service keep their store on the small disk
    return tmpfs / "data"


def fill(disk: Path) -> Path:
    """Write one file until the disk is full."""
    path = disk / "filler"
    chunk = b"\0" * (1 << 20)
    with open(path, "wb") as f:
        try:
            while True:
                f.write(chunk)
                f.flush()
        except OSError as exc:
            assert exc.errno == errno.ENOSPC, exc
    with contextlib.suppress(OSError), open(path, "ab") as f:  # the last pages, byte by byte
        while True:
            f.write(b"\0" * 512)
            f.flush()
    return path


def wait_for(condition, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while not (value := condition()):
        assert time.monotonic() < deadline, f"{what}: not within {timeout_s} s"
        time.sleep(0.05)
    return value


def slot_alive() -> bool:
    return any(t.name == "etamp-job-slot-0" and t.is_alive() for t in threading.enumerate())


def test_a_full_disk_is_507_and_degraded_health_and_the_queue_goes_on_once_space_is_freed(
    make_service, tmpfs, tmp_path
):
    runner = ScriptedRunner(steps=2, step_s=0.01)
    runner.hold = threading.Event()  # the first job runs until the disk is full
    live = make_service(runner, recordings_dir=tmp_path / "recordings", lease_s=2.0)
    client = live.client
    running = submit(client)
    wait_state(client, running, "running")
    filler = fill(tmpfs)

    refused = None
    for _ in range(200):  # the first writes may still fit in the pages SQLite's log holds already
        resp = client.post("/jobs", json=JOB)
        if resp.status_code != 202:
            refused = resp
            break
    assert refused is not None, "the store kept writing on a full disk"
    assert refused.status_code == 507, refused.text
    detail = refused.json()["detail"]
    assert "disk" in detail and "full" in detail and "free space" in detail, detail
    health = wait_for(
        lambda: (h := client.get("/health").json())["status"] == "degraded" and h, 10, "degraded"
    )
    assert any("cannot write" in p and "full" in p for p in health["problems"]), health["problems"]
    assert client.get("/health/ready").status_code == 503

    runner.hold.set()  # the run ends while its outcome cannot be written
    wait_for(lambda: not runner.running, 20, "the run to end")
    assert client.get(f"/jobs/{running}").json()["state"] == "running", "not written yet: the disk is full"
    assert slot_alive(), "the job slot survived the failed writes"

    os.unlink(filler)
    done = wait_state(client, running, {"succeeded", "failed", "cancelled"}, timeout=60)
    assert done["state"] == "succeeded" and done["result"]["cost"] == 10.0, done
    wait_for(lambda: client.get("/health").json()["status"] == "ok", 30, "health back to ok")
    later = submit(client)  # the queue goes on by itself: no restart
    assert wait_state(client, later, {"succeeded", "failed"}, timeout=60)["state"] == "succeeded"
    assert slot_alive()
