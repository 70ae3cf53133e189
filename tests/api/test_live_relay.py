"""The live relay on its own: tailing a recording that a real JobRecording writes in another thread."""

from __future__ import annotations

import asyncio
import threading
import time
from pathlib import Path

from api.live import LiveRelay
from services.recording import JobRecording, read_recording


async def _collect(relay: LiveRelay, job_id: str, path: Path, finished) -> list[tuple[float, bytes]]:
    out = []
    async for piece in relay.stream(job_id, path, finished):
        out.append((time.monotonic(), piece))
    return out


def _writer(
    path: Path, done: threading.Event, *, events: int, gap_s: float, started: threading.Event
) -> None:
    rec = JobRecording(path, "job-relay", tree_interval_s=0.0, snapshot_duty=0)
    started.set()
    for i in range(events):
        rec.on_node_added(i, None if i == 0 else i - 1, "decision", f"n{i}")
        rec.on_iteration(i, {"iterations": i})
        time.sleep(gap_s)
    rec.close()
    done.set()


def test_a_viewer_that_comes_before_the_file_waits_and_follows_it_to_the_end(tmp_path) -> None:
    path = tmp_path / "job.rrd"
    done, started = threading.Event(), threading.Event()
    relay = LiveRelay(poll_s=0.02, state_poll_s=0.05)

    async def main() -> list[tuple[float, bytes]]:
        viewer = asyncio.ensure_future(_collect(relay, "j1", path, done.is_set))
        while relay.viewers("j1") == 0:  # the viewer is connected; the job has not started: no file yet
            await asyncio.sleep(0.01)
        assert not path.exists()
        writer = threading.Thread(
            target=_writer, args=(path, done), kwargs={"events": 30, "gap_s": 0.05, "started": started}
        )
        writer.start()
        pieces = await asyncio.wait_for(viewer, 30)
        writer.join(10)
        return pieces

    pieces = asyncio.run(main())
    data = b"".join(p for _, p in pieces)
    assert data == path.read_bytes()  # all of it, footer included
    assert len(pieces) >= 4 and pieces[-1][0] - pieces[0][0] > 0.5  # as it was written, not at the end
    assert read_recording(path).complete
    assert relay.viewers("j1") == 0 and relay.stats.served == 1 and relay.stats.bytes_sent == len(data)


def test_a_job_that_ends_without_a_recording_ends_the_stream_empty(tmp_path) -> None:
    relay = LiveRelay(poll_s=0.01, state_poll_s=0.01)
    finished = threading.Event()
    threading.Timer(0.1, finished.set).start()
    pieces = asyncio.run(asyncio.wait_for(_collect(relay, "j2", tmp_path / "never.rrd", finished.is_set), 10))
    assert pieces == []


def test_a_replaced_recording_ends_the_stream_of_the_old_one(tmp_path) -> None:
    path = tmp_path / "job.rrd"
    path.write_bytes(b"first attempt's bytes")
    relay = LiveRelay(poll_s=0.01, state_poll_s=0.01)

    async def main() -> list[tuple[float, bytes]]:
        viewer = asyncio.ensure_future(_collect(relay, "j3", path, lambda: False))
        while relay.stats.bytes_sent < len(b"first attempt's bytes"):  # the viewer has the first file
            await asyncio.sleep(0.01)
        fresh = tmp_path / "new.rrd"
        fresh.write_bytes(b"second attempt")
        fresh.replace(path)  # a re-queued job writes its recording anew
        return await asyncio.wait_for(viewer, 10)

    pieces = asyncio.run(main())
    assert b"".join(p for _, p in pieces) == b"first attempt's bytes"
