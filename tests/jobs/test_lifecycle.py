"""The job lifecycle's rules (services.jobs.lifecycle): claims, leases, sweeps and the end of a run, event by
event on a fake clock in milliseconds. No store, no threads, no sleeping: the same rules run against SQLite
and PostgreSQL through the thread adapter in tests/api/test_jobs.py, tests/api/test_full_disk.py and
tests/jobs/test_coordinators.py.
"""

from __future__ import annotations

from typing import Any

from services.jobs.lifecycle import (
    CANCELLED_REASON,
    NO_REASON,
    Action,
    CancelAsked,
    Claim,
    Claimed,
    Event,
    Exit,
    Finish,
    Heartbeat,
    Leave,
    Lifecycle,
    NothingQueued,
    Release,
    Renew,
    Renewed,
    Rules,
    Run,
    RunEnded,
    Start,
    Stop,
    StopRun,
    StoreDone,
    StoreFailed,
    Sweep,
    Tick,
    Wake,
    Written,
)


class FakeClock:
    def __init__(self) -> None:
        self.ms = 0

    def __call__(self) -> int:
        return self.ms


class Harness:
    def __init__(self, **rules: Any) -> None:
        rules.setdefault("lease_ms", 3000)  # renewals, heartbeats and sweeps every second
        self.clock = FakeClock()
        self.machine = Lifecycle(Rules(**rules), self.clock)

    def __call__(self, *events: Event) -> list[Action]:
        out: list[Action] = []
        for event in events:
            out += self.machine.handle(event)
        return out

    def at(self, ms: int) -> list[Action]:
        """Advance the clock to ``ms`` and tick."""
        self.clock.ms = ms
        return self(Tick())

    def running(self, job: str = "j1", slot: int = 0, attempt: int = 1) -> None:
        """Start, then the slot claims ``job``."""
        if not self.machine._started:
            self(Start())
        assert self(Claimed(slot, job, attempt)) == [Run(slot, job, attempt)]


def of(actions: list[Action], kind: type) -> list[Action]:
    return [a for a in actions if isinstance(a, kind)]


def test_start_claims_in_every_slot_and_sends_a_heartbeat():
    h = Harness(max_running=2)
    assert h(Start()) == [Heartbeat(), Claim(0), Claim(1)]


def test_an_empty_queue_is_polled_and_a_wake_claims_at_once():
    h = Harness(poll_ms=1000)
    h(Start(), StoreDone("heartbeat"))
    assert h(NothingQueued(0)) == []
    assert of(h.at(999), Claim) == [], "not before the poll interval"
    assert of(h.at(1000), Claim) == [Claim(0)]
    h(NothingQueued(0))
    assert h(Wake()) == [Claim(0)], "a queued job wakes the idle slot"


def test_a_wake_during_a_claim_that_found_nothing_claims_again():
    h = Harness()
    h(Start())  # slot 0 is claiming
    assert h(Wake()) == [], "the claim in flight may miss the new job..."
    assert h(NothingQueued(0)) == [Claim(0)], "...so it is tried again at once, not after the poll"


def test_a_failing_store_backs_the_slot_off_doubling_to_a_cap_and_a_wake_does_not_hammer_it():
    h = Harness(poll_ms=60_000, backoff_min_ms=200, backoff_max_ms=1000)
    h(Start(), StoreDone("heartbeat"))
    t, gaps = 0, []
    for _ in range(5):
        h(StoreFailed("claim", "disk full", slot=0))
        assert h(Wake()) == [], "no claim during a backoff"
        start = t
        while not of(h.at(t), Claim):
            t += 50
        gaps.append(t - start)
    assert gaps == [200, 400, 800, 1000, 1000]
    assert h(NothingQueued(0)) == [] and h(Wake()) == [Claim(0)], "a claim that got through ends the backoff"


def test_leases_are_renewed_every_third_and_a_cancel_is_the_users():
    h = Harness()
    h.running("j1")
    assert of(h.at(999), Renew) == []
    assert of(h.at(1000), Renew) == [Renew("j1", 1)]
    assert of(h.at(1500), Renew) == [], "one renewal in flight at a time"
    assert h(Renewed("j1", "held")) == []
    assert of(h.at(2500), Renew) == [Renew("j1", 1)], "a third of the lease after the renewal"
    assert h(Renewed("j1", "cancel")) == [StopRun("j1", "user")]
    assert h(CancelAsked("j1")) == [], "asked once"
    assert h(RunEnded(0, "j1", "failed", "search stopped")) == [
        Finish(0, "j1", 1, "cancelled", "search stopped")
    ]
    assert h(Written(0, "j1", True)) == [Claim(0)], "the slot claims the next job"


def test_a_cancelled_run_that_found_a_plan_keeps_it_and_the_reasons_are_filled_in():
    h = Harness(max_running=3)
    h(Start())
    for slot, job in enumerate(("a", "b", "c")):
        h(Claimed(slot, job, 1))
    assert h(CancelAsked("a")) == [StopRun("a", "user")]
    assert h(RunEnded(0, "a", "succeeded")) == [Finish(0, "a", 1, "succeeded", None)]
    h(CancelAsked("b"))
    assert h(RunEnded(1, "b", "cancelled")) == [Finish(1, "b", 1, "cancelled", CANCELLED_REASON)]
    assert h(RunEnded(2, "c", "failed")) == [Finish(2, "c", 1, "failed", NO_REASON)]


def test_a_lost_lease_stops_the_run_and_drops_its_outcome():
    h = Harness()
    h.running("j1", attempt=2)
    h.at(1000)
    assert h(Renewed("j1", "lost")) == [StopRun("j1", "lost")]
    assert h(RunEnded(0, "j1", "succeeded")) == [Leave(0, "j1", lost=True), Claim(0)], "nothing written"


def test_on_a_shared_store_a_lease_not_renewed_for_its_whole_length_is_lost():
    h = Harness(exclusive=False)
    h.running("j1")
    for t in (1000, 2000):
        assert of(h.at(t), Renew) == [Renew("j1", 1)]
        assert h(StoreFailed("renew", "database down", job_id="j1")) == []
    assert of(h.at(2999), StopRun) == []
    assert of(h.at(3000), StopRun) == [StopRun("j1", "lost")], "another coordinator may run it now"


def test_on_an_exclusive_store_a_store_that_cannot_write_costs_the_run_nothing():
    h = Harness(exclusive=True)
    h.running("j1")
    for t in range(1000, 60_000, 1000):
        actions = h.at(t)
        assert not of(actions, StopRun), t
        for renew in of(actions, Renew):
            h(StoreFailed("renew", "disk full", job_id=renew.job_id))
    assert h(RunEnded(0, "j1", "succeeded")) == [Finish(0, "j1", 1, "succeeded", None)]


def test_heartbeats_on_every_store_and_sweeps_only_on_a_shared_one():
    for exclusive, sweeps in ((False, [Sweep()]), (True, [])):
        h = Harness(exclusive=exclusive)
        h(Start())
        actions = h.at(1000)
        assert of(actions, Heartbeat) == [], "the first heartbeat has not come back"
        assert of(actions, Sweep) == sweeps
        h(StoreDone("heartbeat"))
        assert of(h.at(1000), Heartbeat) == [Heartbeat()]
        h(StoreFailed("heartbeat", "down"))
        assert of(h.at(1999), Heartbeat) == [] and of(h.at(2000), Heartbeat) == [Heartbeat()]


def test_a_finish_that_cannot_be_written_is_retried_then_falls_back_to_a_short_failure_record():
    h = Harness(backoff_min_ms=200, backoff_max_ms=5000, fallback_after_ms=30_000)
    h.running("j1")
    assert h(RunEnded(0, "j1", "succeeded")) == [Finish(0, "j1", 1, "succeeded", None)]
    t, tries = 0, []
    while t < 40_000:
        finishes = of(h.at(t), Finish)
        if finishes:
            tries.append((t, finishes[0]))
            h(StoreFailed("finish", "the disk is full", slot=0, job_id="j1"))
        if t == 0:
            h(StoreFailed("finish", "the disk is full", slot=0, job_id="j1"))
        t += 100
    times = [at for at, _ in tries]
    assert times[:4] == [200, 600, 1400, 3000], "backing off"
    early = [f for at, f in tries if at < 30_000]
    late = [f for at, f in tries if at >= 30_000]
    assert all(f.fallback is None for f in early) and late
    assert all(f.state == "succeeded" and f.fallback for f in late), "the outcome first, then the fallback"
    assert "the disk is full" in late[0].fallback and "submit it again" in late[0].fallback
    assert not of(h.at(t), Claim), "the slot does not claim while its write is pending"
    assert h(Written(0, "j1", True)) == [Claim(0)], "once it lands the queue goes on by itself"


def test_stop_asks_runs_to_stop_and_gives_unfinished_jobs_back_on_a_shared_store():
    h = Harness(max_running=3, exclusive=False)
    h(Start())
    h(Claimed(0, "a", 1), Claimed(1, "b", 1), NothingQueued(2))
    assert h(Stop()) == [StopRun("a", "shutdown"), StopRun("b", "shutdown"), Exit(2)]
    assert h(RunEnded(0, "a", "cancelled")) == [Release(0, "a", 1)]
    assert h(Written(0, "a", True)) == [Exit(0)]
    assert h(RunEnded(1, "b", "succeeded")) == [Finish(1, "b", 1, "succeeded", None)], "a plan is kept"
    assert h(Written(1, "b", True)) == [Exit(1)]


def test_stop_on_an_exclusive_store_leaves_the_job_for_the_next_start():
    h = Harness(exclusive=True)
    h.running("a")
    h(Stop())
    assert h(RunEnded(0, "a", "cancelled")) == [Leave(0, "a", lost=False), Exit(0)]


def test_a_claim_that_lands_while_stopping_is_given_back_unrun_and_a_failing_write_is_left():
    h = Harness(max_running=2)
    h(Start())  # both slots claiming
    h(Stop())
    assert h(Claimed(0, "a", 1)) == [Release(0, "a", 1)], "it never runs"
    assert h(StoreFailed("release", "database down", slot=0, job_id="a")) == [Exit(0)]
    assert h(NothingQueued(1)) == [Exit(1)]


def test_a_write_waiting_for_its_retry_is_tried_at_once_on_stop():
    h = Harness()
    h.running("a")
    h(RunEnded(0, "a", "failed", "no plan"))
    h(StoreFailed("finish", "disk full", slot=0, job_id="a"))
    assert of(h(Stop()), Finish) == [Finish(0, "a", 1, "failed", "no plan")]


def test_the_next_due_time_is_one_a_tick_acts_on():
    """The keeper sleeps until next_due_ms: each due time must make the tick do something (or be the
    poll), so it never spins."""
    h = Harness(max_running=2, exclusive=False)
    h(Start(), StoreDone("heartbeat"), NothingQueued(0), Claimed(1, "j", 1))
    for _ in range(20):
        due = h.machine.next_due_ms()
        assert due > h.clock.ms or h.at(due), f"a due time at {due} with nothing to do"
        actions = h.at(max(due, h.clock.ms + 1))
        for a in actions:
            match a:
                case Renew(job_id):
                    h(Renewed(job_id, "held"))
                case Heartbeat():
                    h(StoreDone("heartbeat"))
                case Sweep():
                    h(StoreDone("sweep"))
                case Claim(slot):
                    h(NothingQueued(slot))
