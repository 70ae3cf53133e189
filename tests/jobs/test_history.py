"""Which progress reports a run's history keeps (services.jobs.history): the sampler's bounds and a
sample's shape."""

from __future__ import annotations

import pytest

from services.jobs.history import ProgressSampler, sample_of


def test_the_sampler_bounds_a_run() -> None:
    short = ProgressSampler(60.0, min_interval_s=0.5, max_samples=2000)
    assert short.interval_s == 0.5
    long = ProgressSampler(3600.0, min_interval_s=0.5, max_samples=2000)
    assert long.interval_s == pytest.approx(1.8)  # 3600 s / 2000 samples
    capped = ProgressSampler(1.0, min_interval_s=0.001, max_samples=3)
    t, taken = 0.0, 0
    while t < 10.0:
        if capped.due(t):
            capped.take(t)
            taken += 1
        t += 0.01
    assert taken == 3
    assert sample_of({"a": 1, "b": float("nan"), "c": [1, 2], "d": {"x": 1}, "e": "search", "f": None}) == {
        "a": 1,
        "b": None,
        "e": "search",
        "f": None,
    }
