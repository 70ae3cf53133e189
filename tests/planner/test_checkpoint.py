"""services.planner.checkpoint: a loop's checkpoint raises at its deadline or on request, looking at the clock
only every ``every`` calls (on a fake clock, no sleeping)."""

from __future__ import annotations

import pytest

from services.planner.checkpoint import Checkpoint, Interrupted


def test_the_deadline_is_seen_within_every_calls():
    now = [0.0]
    check = Checkpoint(deadline=10.0, every=4, clock=lambda: now[0])
    for _ in range(100):
        check()  # before the deadline: never
    now[0] = 10.0
    calls = 0
    with pytest.raises(Interrupted) as info:
        while True:
            calls += 1
            check()
    assert info.value.why == "budget" and calls <= 4


def test_a_stop_request_wins_and_now_looks_at_once():
    stopped = [False]
    check = Checkpoint(deadline=None, stopped=lambda: stopped[0], every=1000)
    check.now()
    stopped[0] = True
    with pytest.raises(Interrupted) as info:
        check.now()
    assert info.value.why == "closed"
