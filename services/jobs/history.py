"""A job's progress history: which progress reports are kept, and in what shape.

The coordinator reports progress many times a second; the store keeps a throttled, bounded series of
samples per run of a job, so that a job page opened at any time (during the job or long after it) can
draw the whole curve (``GET /jobs/{id}/progress``) and a dropped event stream can resume where it left
off (SSE ``Last-Event-ID``: a sample's ``seq`` is the id of the progress event that carried it).

Bounded: samples are at least ``min_interval_s`` apart, and further apart for long budgets, so that a run
keeps at most about ``max_samples`` (the last report of a run is always kept, so every curve reaches its
end). A sample holds the report's scalar fields only (the skeleton list and other nested values are the
newest report's business, in ``GET /jobs/{id}``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

MIN_INTERVAL_S = 0.5
MAX_SAMPLES = 2000


@dataclass(frozen=True)
class ProgressSample:
    seq: int  # store-wide increasing: the SSE event id
    attempt: int  # the run of the job (a re-queued job runs again)
    elapsed_s: float | None
    data: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        return {"seq": self.seq, **self.data, "elapsed_s": self.elapsed_s}


def sample_of(progress: dict[str, Any]) -> dict[str, Any]:
    """The scalar fields of a progress report (numbers, strings, booleans; non-finite numbers as None)."""
    out: dict[str, Any] = {}
    for key, value in progress.items():
        if isinstance(value, float) and not math.isfinite(value):
            out[key] = None
        elif value is None or isinstance(value, bool | int | float | str):
            out[key] = value
        elif hasattr(value, "item") and callable(value.item):  # numpy scalars
            out[key] = value.item()
    return out


class ProgressSampler:
    """Says when the next report of one run becomes a stored sample."""

    def __init__(
        self, budget_s: float, *, min_interval_s: float = MIN_INTERVAL_S, max_samples: int = MAX_SAMPLES
    ) -> None:
        self.interval_s = max(min_interval_s, budget_s / max(1, max_samples))
        self.max_samples = max_samples
        self.taken = 0
        self._last = float("-inf")

    def due(self, now: float) -> bool:
        return self.taken < self.max_samples and now - self._last >= self.interval_s

    def take(self, now: float) -> None:
        self.taken += 1
        self._last = now
