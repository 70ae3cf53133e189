"""The worker pool's dispatch rules (services.bus.dispatcher), event by event,
on a fake clock in milliseconds.

The same rules run against real worker processes in tests/e2e/test_bus_pool.py; here each one is reached
directly: no sockets, no processes, no sleeping.
"""

from __future__ import annotations

from typing import Any

from services.bus import codec
from services.bus.dispatcher import (
    Action,
    Cancelled,
    Dispatcher,
    EvaluationError,
    EvaluationLost,
    Event,
    HelloAnswered,
    JobClosed,
    JobOpened,
    PoolClosed,
    QueryEnded,
    Refused,
    ResultArrived,
    Rules,
    SendEvaluation,
    SendFailed,
    SendHello,
    Settle,
    Shutdown,
    Submitted,
    Tick,
    WorkerJoined,
    WorkerLeft,
    WorkersUnavailable,
)
from services.planner.evaluation import EvalResult


class FakeClock:
    def __init__(self) -> None:
        self.ms = 0

    def __call__(self) -> int:
        return self.ms

    def advance(self, ms: int) -> None:
        self.ms += ms


class Harness:
    """A dispatcher, its clock, and what it asked for so far."""

    def __init__(self, **rules: Any) -> None:
        self.clock = FakeClock()
        self.d = Dispatcher(Rules(deployment="t", connect_hint="tcp/r:7447", **rules), clock=self.clock)
        self.actions: list[Action] = []
        self.n = 0

    def __call__(self, *events: Event) -> list[Action]:
        out: list[Action] = []
        for event in events:
            out += self.d.handle(event)
        self.actions += out
        return out

    def worker(self, wid: str, concurrency: int = 1, packages: tuple[str, ...] = ()) -> None:
        self(WorkerJoined(wid), HelloAnswered(wid, concurrency, packages, {"host": "h", "pid": 1}))

    def submit(self, job: str = "job", stream: str = "s") -> str:
        self.n += 1
        tid = f"t{self.n}"
        self(Submitted(tid, job, stream, f"payload {tid}".encode()))
        return tid

    def sends(self, actions: list[Action] | None = None) -> list[tuple[str, str]]:
        """(task, worker) of each SendEvaluation."""
        return [
            (a.tid, a.wid)
            for a in (self.actions if actions is None else actions)
            if isinstance(a, SendEvaluation)
        ]

    def sent(self, tid: str) -> SendEvaluation:
        return [a for a in self.actions if isinstance(a, SendEvaluation) and a.tid == tid][-1]

    def settled(self, tid: str) -> Settle:
        [s] = [a for a in self.actions if isinstance(a, Settle) and a.tid == tid]
        return s

    def lose(self, tid: str) -> None:
        """The current dispatch of ``tid`` is lost, its worker stays usable (it answered garbage)."""
        a = self.sent(tid)
        self(Refused(tid, a.attempt, a.wid, codec.MALFORMED, "bad reply"), QueryEnded(tid, a.attempt, a.wid))

    def crash(self, tid: str) -> None:
        """The current dispatch of ``tid`` ends without a reply (the worker crashed or lost its link)."""
        a = self.sent(tid)
        self(QueryEnded(tid, a.attempt, a.wid))

    def answer(self, tid: str, value: float = 1.0) -> None:
        a = self.sent(tid)
        self(
            ResultArrived(tid, a.attempt, a.wid, EvalResult(True, [("x", value)], elapsed_s=0.01)),
            QueryEnded(tid, a.attempt, a.wid),
        )


def opened(**rules: Any) -> Harness:
    h = Harness(**rules)
    h(JobOpened("job"))
    return h


def test_a_new_worker_is_greeted_and_gets_work_only_once_it_answers() -> None:
    h = opened()
    assert h(WorkerJoined("a")) == [SendHello("a")]
    tid = h.submit()
    assert h.sends() == [(tid, "a")]  # known and alive: it may take work before its hello (concurrency 1)
    h(HelloAnswered("a", 3, (), {}))
    assert h.d.capacity_for(None) == 6 and h.d.ready() == ["a"]


def test_least_loaded_dispatch_up_to_per_slot_per_concurrency_slot() -> None:
    h = opened(per_slot=2)
    h.worker("a")
    h.worker("b", concurrency=2)
    tids = [h.submit() for _ in range(7)]
    assert [w for _, w in h.sends()] == ["a", "b", "b", "a", "b", "b"]  # 2 in flight on a, 4 on b
    assert h.d.stats()["pending"] == 1 and h.d.stats()["in_flight"] == 6
    h.answer(tids[0])  # a slot of a frees: the waiting task goes there
    assert h.sends()[-1] == (tids[6], "a")


def test_a_lost_task_goes_to_a_worker_that_has_not_tried_it() -> None:
    h = opened(per_slot=1)
    for wid in ("a", "b", "c"):
        h.worker(wid)
    first, second, third = h.submit(), h.submit(), h.submit()
    assert h.sends() == [(first, "a"), (second, "b"), (third, "c")]
    h.answer(second)
    h.answer(third)
    h.lose(first)  # a is the least loaded now, but it had the task: b or c gets it
    assert h.sent(first).wid in ("b", "c") and h.sent(first).attempt > 1  # a new dispatch id
    assert h.d.stats()["redispatched"] == 1 and h.d.usable(h.d.workers["a"])


def test_a_lost_task_waits_for_an_untried_worker_rather_than_going_back() -> None:
    h = opened(per_slot=1)
    h.worker("a")
    h.worker("b")
    lost, busy = h.submit(), h.submit()
    assert h.sends() == [(lost, "a"), (busy, "b")]
    h.lose(lost)  # a is free but tried; b is busy: wait for b
    assert h.sends() == [(lost, "a"), (busy, "b")]
    h.answer(busy)
    assert h.sends()[-1] == (lost, "b")


def test_when_every_live_worker_tried_it_any_may_take_it_again() -> None:
    h = opened()
    h.worker("a")
    tid = h.submit()
    h.lose(tid)
    assert h.sends() == [(tid, "a"), (tid, "a")]


def test_a_draining_reply_is_not_a_loss() -> None:
    h = opened(max_attempts=1)  # a single loss would fail it
    h.worker("a")
    h.worker("b")
    tid = h.submit()
    assert h.sends() == [(tid, "a")]
    h(Refused(tid, 1, "a", codec.DRAINING, "worker a is shutting down"))
    assert h.sends() == [(tid, "a"), (tid, "b")]
    h(QueryEnded(tid, 1, "a"))  # the draining worker's query ends: it no longer counts
    assert h.d.tasks[tid].losses == 0 and h.d.stats()["redispatched"] == 0
    assert not h.d.usable(h.d.workers["a"]) and h.d.ready() == ["b"]
    h.answer(tid, 4.0)
    assert h.settled(tid).result is not None and h.settled(tid).result.outputs == [("x", 4.0)]


def test_max_attempts_ends_in_evaluation_lost_naming_each_loss() -> None:
    h = opened(max_attempts=3)
    h.worker("a")
    tid = h.submit(stream="plan-motion")
    for _ in range(3):
        h.lose(tid)
    settle = h.settled(tid)
    assert isinstance(settle.error, EvaluationLost) and settle.result is None
    message = str(settle.error)
    assert "'plan-motion'" in message and "lost 3 times" in message
    assert message.count("a rejected the request (malformed): bad reply") == 3
    assert len(h.sends()) == 3 and h.d.stats()["failed"] == 1 and not h.d.tasks


def test_no_live_workers_past_the_grace_period_ends_in_workers_unavailable() -> None:
    h = opened(no_worker_grace_ms=10_000)
    tid = h.submit()
    h.clock.advance(9_999)
    h(Tick())
    assert not [a for a in h.actions if isinstance(a, Settle)]
    h.clock.advance(1)
    h(Tick())
    error = h.settled(tid).error
    assert isinstance(error, WorkersUnavailable)
    assert "no live workers in deployment 't' for 10 s" in str(error)
    assert "etamp worker --connect tcp/r:7447 --deployment t" in str(error)


def test_the_grace_period_starts_when_the_last_worker_leaves() -> None:
    h = opened(no_worker_grace_ms=3_000, lost_grace_ms=500)
    h.worker("a")
    h.clock.advance(60_000)  # a long life: the grace period counts from its death, not from the start
    tid = h.submit()
    h(WorkerLeft("a"))
    h.clock.advance(500)
    h(Tick())  # its query never ended: the lost grace re-queues the task; no worker to take it
    assert h.d.tasks[tid].worker is None and h.d.workers["a"].lost == 1
    h.clock.advance(2_499)
    h(Tick())
    assert tid in h.d.tasks
    h.clock.advance(1)
    h(Tick())
    assert isinstance(h.settled(tid).error, WorkersUnavailable)


def test_a_worker_that_vanished_is_given_a_lost_grace_before_its_task_moves() -> None:
    h = opened(lost_grace_ms=5_000)
    h.worker("a")
    h.worker("b")
    tid = h.submit()
    h(WorkerLeft("a"))
    h.clock.advance(4_999)
    h(Tick())
    assert h.sends() == [(tid, "a")]
    h.clock.advance(1)
    h(Tick())
    assert h.sends() == [(tid, "a"), (tid, "b")]
    assert "a left the deployment" in h.d.tasks[tid].reasons


def test_the_first_result_wins_and_a_later_one_is_a_duplicate() -> None:
    h = opened(lost_grace_ms=100)
    h.worker("a")
    h.worker("b")
    tid = h.submit()
    h(WorkerLeft("a"))
    h.clock.advance(100)
    h(Tick())
    assert h.sent(tid).wid == "b"
    h(ResultArrived(tid, 1, "a", EvalResult(True, [("x", 1.0)])))  # a was only slow: its result counts
    assert h.settled(tid).result is not None and h.settled(tid).result.worker == "a"
    h(ResultArrived(tid, 2, "b", EvalResult(True, [("x", 1.0)])))
    assert h.d.stats()["duplicates"] == 1 and len([a for a in h.actions if isinstance(a, Settle)]) == 1


def test_a_query_ending_near_the_timeout_is_a_timeout_and_one_ending_early_makes_the_worker_suspect() -> None:
    h = opened(request_timeout_ms=1_000)
    h.worker("a")
    h.worker("b")
    slow = h.submit()
    h.clock.advance(950)
    h.crash(slow)
    assert h.d.workers["a"].timeouts == 1 and h.d.tasks[slow].reasons == ["a timed out after 0.9 s"]
    assert h.d.usable(h.d.workers["a"])
    crashed = h.submit()
    worker = h.sent(crashed).wid
    hellos = h.actions.count(SendHello(worker))
    h.crash(crashed)
    assert h.d.workers[worker].suspect and h.actions.count(SendHello(worker)) == hellos + 1  # asked at once
    assert worker == "a" and worker not in h.d.ready() and h.d.workers["a"].lost == 2
    assert h.sent(crashed).wid != worker
    h(HelloAnswered(worker, 1, (), {}))
    assert worker in h.d.ready()


def test_a_query_zenoh_never_ended_times_out_by_the_timer() -> None:
    h = opened(request_timeout_ms=1_000, timeout_slack_ms=2_000)
    h.worker("a")
    tid = h.submit()
    h.clock.advance(3_001)
    h(Tick())
    assert h.d.tasks[tid].reasons == ["a timed out after 3.0 s"] and h.sends() == [(tid, "a"), (tid, "a")]


def test_a_domain_package_goes_only_to_workers_that_serve_it() -> None:
    h = Harness(per_slot=1)
    h(JobOpened("pkg-job", "examples.blocks1d"), JobOpened("job"))
    h.worker("plain")
    h.worker("served", packages=("examples.blocks1d",))
    first, second = h.submit("pkg-job"), h.submit("pkg-job")
    assert h.sends() == [(first, "served")]  # the second waits for it, though "plain" is free
    other = h.submit("job")
    assert h.sends()[-1] == (other, "plain")
    assert h.d.capacity_for("examples.blocks1d") == 1 and h.d.capacity_for(None) == 2
    h.answer(first)
    assert h.sends()[-1] == (second, "served")


def test_a_domain_package_no_live_worker_serves_fails_with_the_package_named() -> None:
    h = Harness(no_worker_grace_ms=2_000)
    h(JobOpened("pkg-job", "examples.kitchen"))
    h.worker("plain")
    tid = h.submit("pkg-job")
    h.clock.advance(1_999)
    h(Tick())
    assert tid in h.d.tasks and not h.sends()
    h.clock.advance(1)
    h(Tick())
    error = h.settled(tid).error
    assert isinstance(error, WorkersUnavailable)
    assert "serves domain package 'examples.kitchen'" in str(error) and "--package examples.kitchen" in str(
        error
    )


def test_a_scene_or_backend_error_ends_the_evaluation_and_a_version_mismatch_retires_the_worker() -> None:
    h = opened()
    h.worker("a")
    h.worker("old")
    broken = h.submit()
    h(Refused(broken, 1, "a", codec.BACKEND, "sample-pose raised KeyError"))
    assert isinstance(h.settled(broken).error, EvaluationError) and "KeyError" in str(h.settled(broken).error)
    moved = h.submit()
    h(Refused(moved, 1, h.sent(moved).wid, codec.VERSION_MISMATCH, "speaks v2"))
    assert h.d.workers[h.sends()[1][1]].draining and h.d.tasks[moved].losses == 1


def test_a_cancelled_task_that_was_not_sent_is_never_sent() -> None:
    h = opened(per_slot=1)
    h.worker("a")
    running, waiting = h.submit(), h.submit()
    h(Cancelled(waiting))
    h.answer(running)
    assert h.sends() == [(running, "a")] and not h.d.tasks and h.d.stats()["pending"] == 0


def test_a_closed_job_fails_its_outstanding_tasks_and_takes_no_more() -> None:
    h = opened()
    tid = h.submit()
    h(JobClosed("job"))
    assert isinstance(h.settled(tid).error, PoolClosed) and "job job was closed" in str(h.settled(tid).error)
    late = h.submit()
    assert isinstance(h.settled(late).error, PoolClosed) and "is closed" in str(h.settled(late).error)
    assert h.d.stats()["submitted"] == 1


def test_a_send_that_fails_is_a_lost_dispatch() -> None:
    h = opened()
    h.worker("a")
    h.worker("b")
    tid = h.submit()
    h(SendFailed(tid, 1, "a", "session closed"))
    assert h.sends() == [(tid, "a"), (tid, "b")] and h.d.tasks[tid].reasons == [
        "could not send to a: session closed"
    ]
    assert h.d.workers["a"].in_flight == {}


def test_shutdown_fails_everything_outstanding() -> None:
    h = opened()
    h.worker("a")
    tids = [h.submit() for _ in range(3)]
    h(Shutdown())
    assert all(isinstance(h.settled(t).error, PoolClosed) for t in tids) and not h.d.tasks


def test_workers_that_left_long_ago_are_forgotten_and_live_ones_refreshed() -> None:
    h = opened(refresh_ms=5_000, forget_ms=300_000)
    h.worker("a")
    h.worker("gone")
    h(WorkerLeft("gone"))
    h.clock.advance(5_001)
    assert h(Tick()) == [SendHello("a")]
    h.clock.advance(300_000)
    h(Tick())
    assert list(h.d.workers) == ["a"]
