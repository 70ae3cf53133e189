"""A recording stream with the job's search timelines: ``iteration`` (playouts finished) and
``search_time`` (seconds since the recording opened), on which the search, the metrics and the logs go."""

from __future__ import annotations

import time

import rerun as rr

from services.recording import paths


def at_zero() -> list[rr.TimeColumn]:
    """Time 0 of every timeline: where a moving thing's first pose goes, so later frames can move it."""
    return [
        rr.TimeColumn(paths.PLAN, duration=[0.0]),
        rr.TimeColumn(paths.SEARCH_TIME, duration=[0.0]),
        rr.TimeColumn(paths.ITERATION, sequence=[0]),
    ]


class SearchTimelines:
    """``rec`` with the search's clock and playout count; :meth:`now` stamps the next logs with both."""

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.t0 = time.monotonic()
        self.iteration = 0

    def elapsed(self) -> float:
        return time.monotonic() - self.t0

    def now(self) -> None:
        """Put the next logs on the search timelines only (and not on ``plan``)."""
        self.rec.reset_time()
        self.rec.set_time(paths.ITERATION, sequence=self.iteration)
        self.rec.set_time(paths.SEARCH_TIME, duration=self.elapsed())

    def text(self, entity: str, text: str, level: str = "INFO") -> None:
        self.now()
        self.rec.log(entity, rr.TextLog(text, level=level))

    def scalar(self, entity: str, value: float) -> None:
        """One number at the current stamp (call :meth:`now` first where the stamp may be stale)."""
        self.rec.log(entity, rr.Scalars(float(value)))
