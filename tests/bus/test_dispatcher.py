"""The worker pool's dispatch rules (services.bus.dispatcher), event by event,
on a fake clock in milliseconds.

The same rules run against real worker processes in tests/e2e/test_bus_pool.py; here each one is reached
directly: no sockets, no processes, no sleeping.
"""

from __future__ import annotations

from typing import Any

from services.bus import codec
from services.bus.dispatcher import (
    DEFAULT_NO_WORKER_GRACE_S,
    DEFAULT_ROUTER_GRACE_S,
    Action,
    BatchRefused,
    Cancelled,
    Dispatcher,
    EvaluationError,
    EvaluationLost,
    Event,
    HelloAnswered,
    JobClosed,
    JobOpened,
    PoolClosed,
    Refused,
    ResultArrived,
    Rules,
    SendBatch,
    SendFailed,
    SendHello,
    Settle,
    Shutdown,
    Submitted,
    Tick,
    WorkerDraining,
    WorkerIncompatible,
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

    def together(self, *events: Event) -> list[Action]:
        """Events that arrive in one wake-up (the adapter hands them over at once)."""
        out = self.d.handle_all(events)
        self.actions += out
        return out

    def worker(self, wid: str, concurrency: int = 1, packages: tuple[str, ...] = (), states: int = 0) -> None:
        self(WorkerJoined(wid), HelloAnswered(wid, concurrency, packages, {"host": "h", "pid": 1}, states))

    def submit(self, job: str = "job", stream: str = "s", state: tuple[str, bytes] | None = None) -> int:
        self.n += 1
        self(Submitted(self.n, job, stream, f"payload {self.n}".encode(), state))
        return self.n

    def batches(self, actions: list[Action] | None = None) -> list[SendBatch]:
        return [a for a in (self.actions if actions is None else actions) if isinstance(a, SendBatch)]

    def sends(self, actions: list[Action] | None = None) -> list[tuple[int, str]]:
        """(task, worker) of each evaluation sent, in order."""
        return [(tid, b.wid) for b in self.batches(actions) for tid, _, _ in b.items]

    def sent(self, tid: int) -> tuple[int, str]:
        """(attempt, worker) of the last dispatch of ``tid``."""
        return [(attempt, b.wid) for b in self.batches() for t, attempt, _ in b.items if t == tid][-1]

    def settled(self, tid: int) -> Settle:
        [s] = [a for a in self.actions if isinstance(a, Settle) and a.tid == tid]
        return s

    def lose(self, tid: int) -> None:
        """The worker answers garbage for the current dispatch of ``tid``; it stays usable."""
        attempt, wid = self.sent(tid)
        self(Refused(tid, attempt, wid, codec.MALFORMED, "bad reply"))

    def answer(self, tid: int, value: float = 1.0) -> None:
        attempt, wid = self.sent(tid)
        self(ResultArrived(tid, attempt, wid, EvalResult(True, [["x", value]], elapsed_s=0.01)))


def opened(**rules: Any) -> Harness:
    h = Harness(**rules)
    h(JobOpened("job"))
    return h


def test_a_new_worker_is_greeted_and_gets_work_only_once_it_answers() -> None:
    h = opened()
    assert h(WorkerJoined("a")) == [SendHello("a")]
    tid = h.submit()
    assert h.sends() == []  # its hello tells the wire protocol it speaks: no work before it
    h(HelloAnswered("a", 3, (), {}))
    assert h.sends() == [(tid, "a")]
    assert h.d.capacity_for(None) == 6 and h.d.ready() == ["a"]


def test_least_loaded_dispatch_up_to_per_slot_per_concurrency_slot() -> None:
    h = opened(per_slot=2)
    h.worker("a")
    h.worker("b", concurrency=2)
    tids = [h.submit() for _ in range(7)]
    # a: 2 in flight (1 slot x 2); b's 4 slots are refilled two at a time once it is busy, so it holds 3
    assert [w for _, w in h.sends()] == ["a", "b", "b", "a", "b"]
    assert h.d.stats()["pending"] == 2 and h.d.stats()["in_flight"] == 5
    h.answer(tids[0])  # a slot of a frees: the first waiting task goes there
    assert h.sends()[-1] == (tids[5], "a")


def test_evaluations_freed_together_travel_in_one_batch() -> None:
    h = opened(per_slot=2)
    h.worker("a", concurrency=4)  # 8 in flight at most; once busy, refilled when 4 are free
    tids = [h.submit() for _ in range(14)]
    assert len(h.sends()) == 5 and h.d.stats()["pending"] == 9  # one by one until half its room is used
    attempts = {tid: h.sent(tid)[0] for tid in tids[:4]}
    out = h.together(*(ResultArrived(t, attempts[t], "a", EvalResult(True, [[1]])) for t in tids[:4]))
    [batch] = h.batches(out)
    assert [tid for tid, _, _ in batch.items] == tids[5:12]  # all the room it has, in one message
    h.answer(tids[4])  # one slot frees: fewer than half are free, nothing is sent yet
    assert len(h.sends()) == 12 and h.d.stats()["pending"] == 2


def test_a_burst_of_submissions_is_one_message_per_worker() -> None:
    h = opened(per_slot=2)
    h.worker("a", concurrency=4)
    h.worker("b", concurrency=4)
    out = h.together(*(Submitted(i, "job", "s", b"p", None) for i in range(1, 13)))
    assert sorted((b.wid, len(b.items)) for b in h.batches(out)) == [("a", 6), ("b", 6)]


def test_batches_are_cut_at_the_count_and_size_limits() -> None:
    h = opened(per_slot=1, max_batch=3, max_batch_bytes=40)
    h.worker("a", concurrency=10)
    out = h.together(*(Submitted(i, "job", "s", b"x" * 12, None) for i in range(1, 9)))
    sizes = [len(b.items) for b in h.batches(out)]
    assert sizes == [3, 3, 2] and sum(sizes) == 8  # 3 x 12 bytes fit in 40, a fourth would not
    assert len({b.bid for b in h.batches(out)}) == 3


def test_a_world_state_goes_to_each_worker_once_and_again_when_it_lost_it() -> None:
    h = opened(per_slot=1)
    h.worker("a", states=2)
    h.worker("b", states=2)
    s1, s2, s3 = (("d1", b"state-1"), ("d2", b"state-2"), ("d3", b"state-3"))

    def shipped(tid: int) -> list[str]:
        [batch] = [b for b in h.batches() if any(t == tid for t, _, _ in b.items)][-1:]
        return [d for d, _ in batch.states]

    first = h.submit(state=s1)
    h.answer(first)
    assert shipped(first) == ["d1"]
    h(WorkerLeft("b"))  # only a now
    again = h.submit(state=s1)
    assert h.sent(again)[1] == "a" and shipped(again) == []  # a holds it: the request names its digest
    h.answer(again)
    for state in (s2, s3):  # a's cache holds 2: d1 is the least recently used and goes
        h.answer(h.submit(state=state))
    back = h.submit(state=s1)
    assert shipped(back) == ["d1"]
    # a worker that does not hold a state after all (restarted under its id): sent again with it, no loss
    attempt, wid = h.sent(back)
    h(Refused(back, attempt, wid, codec.STATE, "does not hold state d1"))
    assert h.sent(back)[0] > attempt and shipped(back) == ["d1"] and h.d.tasks[back].losses == 0
    assert h.d.stats()["state_misses"] == 1


def test_a_lost_task_goes_to_a_worker_that_has_not_tried_it() -> None:
    h = opened(per_slot=1)
    for wid in ("a", "b", "c"):
        h.worker(wid)
    first, second, third = h.submit(), h.submit(), h.submit()
    assert h.sends() == [(first, "a"), (second, "b"), (third, "c")]
    h.answer(second)
    h.answer(third)
    h.lose(first)  # a is the least loaded now, but it had the task: b or c gets it
    assert h.sent(first)[1] in ("b", "c") and h.sent(first)[0] > 1  # a new dispatch id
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
    assert h.d.tasks[tid].losses == 0 and h.d.stats()["redispatched"] == 0
    assert not h.d.usable(h.d.workers["a"]) and h.d.ready() == ["b"]
    h.answer(tid, 4.0)
    assert h.settled(tid).result is not None and h.settled(tid).result.outputs == [["x", 4.0]]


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


def test_the_default_grace_outlasts_a_router_outage_the_workers_ride_out() -> None:
    assert Rules().no_worker_grace_ms >= DEFAULT_ROUTER_GRACE_S * 1000
    assert DEFAULT_NO_WORKER_GRACE_S >= DEFAULT_ROUTER_GRACE_S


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


def test_an_outage_shorter_than_the_grace_fails_nothing_and_the_work_goes_out_again() -> None:
    h = opened(no_worker_grace_ms=60_000)
    h.worker("a", concurrency=2)
    h.worker("b", concurrency=2)
    tids = [h.submit() for _ in range(12)]
    h.answer(tids[0])
    h(WorkerLeft("a"), WorkerLeft("b"))  # the router is gone: every token with it
    assert all(t.worker is None for t in h.d.tasks.values())  # what they held waits again
    h.clock.advance(45_000)  # longer than the workers' router grace would let them wait
    h(Tick())
    assert not [a for a in h.actions if isinstance(a, Settle) and a.error is not None]
    h.worker("a", concurrency=2)  # back, under the same ids
    h.worker("b", concurrency=2)
    for tid in tids[1:]:
        while tid in h.d.tasks:
            h.answer(tid)
    assert all(h.settled(t).result is not None for t in tids) and h.d.stats()["failed"] == 0


def test_the_grace_period_starts_when_the_last_worker_leaves() -> None:
    h = opened(no_worker_grace_ms=3_000)
    h.worker("a")
    h.clock.advance(60_000)  # a long life: the grace period counts from its death, not from the start
    tid = h.submit()
    h(WorkerLeft("a"))
    assert h.d.tasks[tid].worker is None and h.d.workers["a"].lost == 1  # back in the queue at once
    h.clock.advance(2_999)
    h(Tick())
    assert tid in h.d.tasks
    h.clock.advance(1)
    h(Tick())
    assert isinstance(h.settled(tid).error, WorkersUnavailable)


def test_a_killed_workers_batch_goes_elsewhere_whole_or_in_part() -> None:
    h = opened(per_slot=2)
    h.worker("a", concurrency=2)
    tids = [h.submit() for _ in range(4)]
    assert {w for _, w in h.sends()} == {"a"}
    h.answer(tids[0])
    h.answer(tids[1])  # half of a's work is done when it dies
    h.worker("b", concurrency=2)
    h(WorkerLeft("a"))  # no draining notice: killed, or its link lost
    moved = [tid for tid, w in h.sends() if w == "b"]
    assert sorted(moved) == tids[2:]  # the unanswered part, at once, and nothing twice
    assert all("a left the deployment" in h.d.tasks[t].reasons[0] for t in moved)
    for tid in moved:
        h.answer(tid)
    assert h.d.stats()["completed"] == 4 and h.d.stats()["duplicates"] == 0


def test_a_draining_worker_keeps_what_it_holds_until_the_lost_grace() -> None:
    h = opened(lost_grace_ms=5_000)
    h.worker("a")
    h.worker("b")
    held, late = h.submit(), h.submit()
    assert h.sends() == [(held, "a"), (late, "b")]
    h(WorkerDraining("a"), WorkerLeft("a"))  # it announced its stop, then its token went
    h.answer(held)  # it answers what it held
    assert h.settled(held).result is not None and h.d.stats()["redispatched"] == 0
    h(WorkerDraining("b"), WorkerLeft("b"))
    h.worker("c")
    h.clock.advance(4_999)
    h(Tick())
    assert h.sent(late)[1] == "b"
    h.clock.advance(1)
    h(Tick())
    assert h.sent(late)[1] == "c" and "while draining" in h.d.tasks[late].reasons[0]


def test_the_first_result_wins_and_a_later_one_is_a_duplicate() -> None:
    h = opened(lost_grace_ms=100)
    h.worker("a")
    h.worker("b")
    tid = h.submit()
    h(WorkerDraining("a"), WorkerLeft("a"))
    h.clock.advance(100)
    h(Tick())
    assert h.sent(tid)[1] == "b"
    h(ResultArrived(tid, 1, "a", EvalResult(True, [["x", 1.0]])))  # a was only slow: its result counts
    assert h.settled(tid).result is not None and h.settled(tid).result.worker == "a"
    h(ResultArrived(tid, h.sent(tid)[0], "b", EvalResult(True, [["x", 1.0]])))
    assert h.d.stats()["duplicates"] == 1 and len([a for a in h.actions if isinstance(a, Settle)]) == 1
    assert h.d.workers["b"].in_flight == {}


def test_an_answer_from_a_worker_that_was_never_sent_the_task_is_ignored() -> None:
    h = opened()
    h.worker("a")
    h.worker("b")
    tid = h.submit()
    assert h.sent(tid)[1] == "a"
    h(ResultArrived(tid, 1, "b", EvalResult(True, [["forged"]])))
    h(Refused(tid, 1, "b", codec.BACKEND, "forged"))
    assert tid in h.d.tasks and h.d.stats()["completed"] == 0
    h.answer(tid)
    assert h.settled(tid).result is not None and h.settled(tid).result.outputs == [["x", 1.0]]


def test_an_unanswered_evaluation_times_out_and_its_worker_is_suspect_until_it_answers() -> None:
    h = opened(request_timeout_ms=1_000, per_slot=2)
    h.worker("a")
    h.worker("b")
    slow = h.submit()
    assert h.sent(slow)[1] == "a"
    h.clock.advance(2_000)  # it may wait behind one other per slot: 2 x the request timeout
    h(Tick())
    assert h.sent(slow)[1] == "a"
    hellos = h.actions.count(SendHello("a"))
    h.clock.advance(1)
    h(Tick())
    assert h.sent(slow)[1] == "b" and h.d.tasks[slow].reasons == ["a did not answer within 2.0 s"]
    assert h.d.workers["a"].suspect and h.d.workers["a"].timeouts == 1
    assert h.actions.count(SendHello("a")) == hellos + 1 and "a" not in h.d.ready()
    h(HelloAnswered("a", 1, (), {}))
    assert "a" in h.d.ready()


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
    attempt, wid = h.sent(broken)
    h(Refused(broken, attempt, wid, codec.BACKEND, "sample-pose raised KeyError"))
    assert isinstance(h.settled(broken).error, EvaluationError) and "KeyError" in str(h.settled(broken).error)
    moved = h.submit()
    attempt, wid = h.sent(moved)
    h(Refused(moved, attempt, wid, codec.VERSION_MISMATCH, "speaks v3"))
    assert h.d.workers[wid].incompatible == "speaks v3" and h.d.tasks[moved].losses == 1
    assert h.sent(moved)[1] != wid


def test_a_worker_of_another_protocol_version_never_gets_work_and_the_failure_says_why() -> None:
    h = opened(no_worker_grace_ms=1_000)
    h(WorkerJoined("old"))
    reason = "the other side speaks wire protocol 1 (JSON; this side speaks 2)"
    h(WorkerIncompatible("old", reason))
    tid = h.submit()
    h.clock.advance(1_000)
    h(Tick())
    assert h.sends() == [] and h.actions.count(SendHello("old")) == 1  # greeted once, then left alone
    error = str(h.settled(tid).error)
    assert "speaks this coordinator's wire protocol 2" in error and "old: " + reason in error
    assert "same etamp version" in error


def test_a_batch_the_worker_could_not_read_is_lost_whole() -> None:
    h = opened(per_slot=2)
    h.worker("a", concurrency=2, states=8)
    h.worker("b", concurrency=2)
    out = h.together(*(Submitted(i, "job", "s", b"p", ("d1", b"s1")) for i in range(1, 5)))
    [batch_a] = [b for b in h.batches(out) if b.wid == "a"]
    h(BatchRefused(batch_a.bid, "a", codec.MALFORMED, "cannot read it"))
    lost = [tid for tid, _, _ in batch_a.items]
    assert all(h.d.tasks[t].losses == 1 for t in lost) and not h.d.workers["a"].states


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


def test_a_send_that_fails_is_a_lost_batch() -> None:
    h = opened()
    h.worker("a")
    h.worker("b")
    tid = h.submit()
    [batch] = h.batches()
    h(SendFailed(batch.bid, "a", "session closed"))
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


def test_a_departed_worker_is_listed_for_the_forget_grace_and_live_ones_refreshed() -> None:
    h = opened(refresh_ms=5_000, forget_ms=10_000)
    h.worker("a")
    h.worker("gone")
    h(WorkerLeft("gone"))
    h.clock.advance(5_001)
    assert h(Tick()) == [SendHello("a")]
    assert "gone" in h.d.workers and not h.d.workers["gone"].alive
    h.clock.advance(5_000)
    h(Tick())
    assert list(h.d.workers) == ["a"]
