"""The live view of a running job: its recording file relayed to viewers while the coordinator writes it.

A job's recording is one ``.rrd`` file that the coordinator's Rerun file sink appends to as the job runs
(the SDK flushes about every 200 ms). A Rerun viewer (the web viewer in the dashboard, or the native
``rerun URL``) reads an ``.rrd`` served over HTTP as a stream and shows each chunk as it arrives, so the
live view is that file's bytes sent as they are written, on an HTTP response that ends when the job ends:

- every viewer starts at byte 0, so a viewer that connects late gets everything from the start;
- the bytes are the file's, so what a viewer saw live is what the finished file holds (the viewer
  deduplicates the chunks if it opens the finished file afterwards);
- nothing runs in the planner for it: no second sink, no server in the job's process, no extra port.

:class:`LiveRelay` tails one file per viewer (a poll every ``poll_s``) and counts its viewers.
"""

from __future__ import annotations

import asyncio
import logging
import os
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

log = logging.getLogger(__name__)

POLL_S = 0.1  # how often a viewer's tail looks for new bytes; the SDK itself flushes every 0.2 s
STATE_POLL_S = 0.5  # how often an idle tail asks whether the job has ended
CHUNK_BYTES = 1 << 20  # the most sent in one piece (a late viewer catching up on a long recording)


@dataclass
class RelayStats:
    viewers: int = 0  # connected now
    served: int = 0  # viewers since the service started
    bytes_sent: int = 0
    per_job: dict[str, int] = field(default_factory=dict)  # job id -> viewers connected now


class LiveRelay:
    """Streams growing recording files to any number of viewers (one async generator each)."""

    def __init__(self, *, poll_s: float = POLL_S, state_poll_s: float = STATE_POLL_S) -> None:
        self.poll_s = poll_s
        self.state_poll_s = state_poll_s
        self.stats = RelayStats()

    def viewers(self, job_id: str) -> int:
        return self.stats.per_job.get(job_id, 0)

    async def stream(self, job_id: str, path: Path, finished: Callable[[], bool]) -> AsyncIterator[bytes]:
        """The bytes of ``path`` from its start, then each new byte as it is written, until ``finished()``
        is true and everything is sent. ``finished`` is the job's end as the store has it: the runner
        closes the recording (writes its footer) before the job is marked finished.

        The stream also ends when the file is replaced (a re-queued job starts a new recording) or, with
        nothing sent, when the job ends without ever writing one."""
        stats = self.stats
        stats.viewers += 1
        stats.served += 1
        stats.per_job[job_id] = stats.per_job.get(job_id, 0) + 1
        sent = 0
        started = time.monotonic()
        try:
            async for piece in self._tail(path, finished):
                sent += len(piece)
                stats.bytes_sent += len(piece)
                yield piece
        finally:
            stats.viewers -= 1
            left = stats.per_job.get(job_id, 1) - 1
            if left:
                stats.per_job[job_id] = left
            else:
                stats.per_job.pop(job_id, None)
            log.debug("live view of job %s: %d bytes in %.1f s", job_id, sent, time.monotonic() - started)

    async def _tail(self, path: Path, finished: Callable[[], bool]) -> AsyncIterator[bytes]:
        f = None
        last_state_check = float("-inf")
        try:
            while True:
                if f is None:
                    f = _open(path)
                if f is not None:
                    piece = f.read(CHUNK_BYTES)
                    if piece:
                        yield piece
                        await asyncio.sleep(0)  # let other viewers and requests run between pieces
                        continue
                    if _replaced(f, path):
                        log.info(
                            "live view: %s was replaced (the job started again); ending this stream", path
                        )
                        return
                now = time.monotonic()
                if now - last_state_check >= self.state_poll_s:
                    last_state_check = now
                    if finished():
                        if f is None:  # the job ended without a recording
                            return
                        piece = f.read()  # the footer written just before the end
                        while piece:
                            yield piece
                            piece = f.read(CHUNK_BYTES)
                        return
                await asyncio.sleep(self.poll_s)
        finally:
            if f is not None:
                f.close()


def _open(path: Path) -> BinaryIO | None:
    try:
        return open(path, "rb")
    except FileNotFoundError:
        return None  # not written yet: the job has not started


def _replaced(f: BinaryIO, path: Path) -> bool:
    """Whether ``path`` now names another file than the open ``f`` (or a truncated one)."""
    try:
        now = os.stat(path)
    except FileNotFoundError:
        return True
    mine = os.fstat(f.fileno())
    return (now.st_ino, now.st_dev) != (mine.st_ino, mine.st_dev) or now.st_size < f.tell()
