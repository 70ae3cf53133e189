"""Playouts in flight (services/planner/search/inflight.py): the loop that keeps them waiting on futures.

Real futures, completed by the test itself in ``poll_s`` (called just before the loop waits), so nothing
here waits on a clock.
"""

from __future__ import annotations

from concurrent.futures import Future

import pytest

from services.planner.evaluation import EvalResult, EvaluatorUnavailable
from services.planner.search.inflight import Playout, advance, drive, result_of


class Flight:
    """Playouts that each wait on one unfinished future, then end at a leaf."""

    def __init__(self) -> None:
        self.futures: list[Future[EvalResult]] = []
        self.received: list[EvalResult] = []
        self.closed = 0
        self.finished = 0
        self.most_waiting = 0

    def playout(self) -> Playout:
        future: Future[EvalResult] = Future()
        self.futures.append(future)
        try:
            self.received.append((yield future))
        except GeneratorExit:
            self.closed += 1
            raise
        self.finished += 1
        return True

    def complete(self) -> float:
        waiting = [f for f in self.futures if not f.done()]
        self.most_waiting = max(self.most_waiting, len(waiting))
        for i, f in enumerate(waiting):
            f.set_result(EvalResult(ok=True, outputs=[[i]]))
        return 1.0


def test_no_more_than_in_flight_playouts_wait_and_each_is_resumed_with_its_result() -> None:
    flight = Flight()
    why = drive(flight.playout, lambda: "enough" if flight.finished >= 4 else None, 2, flight.complete)
    assert why == "enough" and flight.finished == 4
    assert flight.most_waiting == 2  # started two, waited for them, then started more
    assert all(r.ok for r in flight.received) and flight.closed == 0


def test_a_stop_cancels_what_is_in_flight_and_closes_its_playouts() -> None:
    flight = Flight()
    why = drive(flight.playout, lambda: "budget" if len(flight.futures) >= 3 else None, 3, flight.complete)
    assert why == "budget" and flight.finished == 0
    assert flight.closed == 3 and all(f.cancelled() for f in flight.futures)


def test_a_playout_stalled_with_nothing_in_flight_ends_the_loop_instead_of_spinning() -> None:
    def stalled() -> Playout:
        return False
        yield  # a generator that never waits

    assert drive(stalled, lambda: None, 4, lambda: 0.0) == "no progress"


def test_finished_futures_are_sent_straight_back_without_waiting() -> None:
    def cached() -> Playout:
        for i in range(3):
            done: Future[EvalResult] = Future()
            done.set_result(EvalResult(ok=True, outputs=[[i]]))
            yield done
        return None  # its path closed

    waiting: dict[Future[EvalResult], list[Playout]] = {}
    assert advance(cached(), None, waiting) == "closed" and not waiting


def test_an_evaluator_error_fails_one_stream_but_an_unavailable_evaluator_ends_the_search() -> None:
    broken: Future[EvalResult] = Future()
    broken.set_exception(ValueError("no such stream"))
    result = result_of(broken)
    assert not result.ok and result.reason == "evaluator error ValueError: no such stream"
    gone: Future[EvalResult] = Future()
    gone.set_exception(EvaluatorUnavailable("no live worker"))
    with pytest.raises(EvaluatorUnavailable, match="no live worker"):
        result_of(gone)
