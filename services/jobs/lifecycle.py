"""A coordinator's job lifecycle as rules, with no I/O: typed events in, actions out (as the worker pool's
``services/bus/dispatcher.py``).

:class:`Lifecycle` decides when each job slot claims a job, when leases are renewed, when the coordinator
sends its heartbeat and sweeps the expired leases of others, when a run is stopped, and what becomes of a
run that ended. The thread adapter (``job_queue.py``) carries the actions out against the store and the
runner and feeds back what happened. Time is a clock in milliseconds handed in, so every rule is
unit-tested on a fake clock (``tests/jobs/test_lifecycle.py``); nothing here imports FastAPI, a store or a
thread.

The rules:

- **Claims.** An idle slot claims at once when the queue starts or hears that a job was queued (a wake),
  else every ``poll_ms``. A claim that finds nothing waits for the next wake or poll. A store that fails
  (unreachable, disk full) backs the slot off, from ``backoff_min_ms`` doubling to ``backoff_max_ms``; a
  wake does not cut a backoff short (a failing store is not hammered).
- **Leases.** A running job's lease is renewed every ``lease_ms / 3``. A renewal answered ``cancel`` stops
  the run as the user's cancel; ``lost`` (the job was taken over, or ended) stops it as lost: its outcome
  is dropped. On a shared store a run whose renewals did not get through for a whole lease is stopped as
  lost (another coordinator may run it now). On an exclusive store (SQLite: one owner) nobody can take the
  job over, so a store that cannot write (a full disk) does not cost the run: it goes on and the renewal
  is retried.
- **Heartbeat and sweep** every ``lease_ms / 3``; the sweep (re-queue or fail jobs whose coordinator
  stopped renewing) only on a shared store.
- **The end of a run.** Lost: nothing is written. Stopped by a shutdown without a plan: given back to the
  queue on a shared store (another coordinator resumes it), left ``running`` on an exclusive one (the next
  start's ``--on-restart`` policy). Cancelled by the user without a plan: ``cancelled``. Otherwise its own
  state, and a failure always with a reason. The write is retried with the backoff until it lands; once it
  has failed for ``fallback_after_ms`` each retry tries the outcome first and then a short failure record
  naming the store's problem (a plan too large for the space left is then not retried forever). Only after
  the write does the slot claim again: a slot never dies of a store error.
- **Stop.** Every run is asked to stop (shutdown), idle slots exit, a claim that lands while stopping is
  given back at once (it never ran), and a write that fails while stopping is left to the next start.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

Clock = Callable[[], int]  # monotonic time in milliseconds
StopWhy = Literal["user", "lost", "shutdown"]
Finished = Literal["succeeded", "failed", "cancelled"]
StoreOp = Literal["claim", "finish", "release", "renew", "heartbeat", "sweep"]

CANCELLED_REASON = "cancelled by request"
NO_REASON = "the planner failed without giving a reason; see the coordinator's log"


@dataclass(frozen=True)
class Rules:
    """The lifecycle's settings (durations in milliseconds)."""

    max_running: int = 1
    lease_ms: int = 10_000
    poll_ms: int = 1_000
    exclusive: bool = False  # one owner of the store (SQLite): no other coordinator can take a job over
    backoff_min_ms: int = 200
    backoff_max_ms: int = 5_000
    fallback_after_ms: int = 30_000

    @property
    def renew_every_ms(self) -> int:
        return max(50, self.lease_ms // 3)


# -- events ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Start:
    """The queue starts: claim in every slot, send the first heartbeat."""


@dataclass(frozen=True)
class Wake:
    """A job was queued (the store's ``jobs`` signal), or the store's connection came back."""


@dataclass(frozen=True)
class Tick:
    """Time passed: claims due after a poll or a backoff, renewals, heartbeat, sweep, writes to retry."""


@dataclass(frozen=True)
class Claimed:
    slot: int
    job_id: str
    attempt: int


@dataclass(frozen=True)
class NothingQueued:
    slot: int


@dataclass(frozen=True)
class StoreFailed:
    """A store operation did not get through; ``message`` says why (the store's own words)."""

    op: StoreOp
    message: str
    slot: int | None = None
    job_id: str | None = None


@dataclass(frozen=True)
class StoreDone:
    """A keeper operation (heartbeat, sweep) got through."""

    op: StoreOp


@dataclass(frozen=True)
class Renewed:
    job_id: str
    status: Literal["held", "cancel", "lost"]


@dataclass(frozen=True)
class CancelAsked:
    """The ``cancel`` signal for a job (a user cancelled it through some API process)."""

    job_id: str


@dataclass(frozen=True)
class RunEnded:
    """The runner returned: ``status`` and ``reason`` of its outcome (``succeeded`` means with a plan)."""

    slot: int
    job_id: str
    status: Finished
    reason: str | None = None


@dataclass(frozen=True)
class Written:
    """The end of a run (a finish or a release) was written; ``landed`` false: the store refused it
    (the job is no longer this run's: its lease was lost)."""

    slot: int
    job_id: str
    landed: bool


@dataclass(frozen=True)
class Stop:
    """The queue stops."""


Event = (
    Start
    | Wake
    | Tick
    | Claimed
    | NothingQueued
    | StoreFailed
    | StoreDone
    | Renewed
    | CancelAsked
    | RunEnded
    | Written
    | Stop
)


# -- actions -----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Claim:
    slot: int


@dataclass(frozen=True)
class Run:
    slot: int
    job_id: str
    attempt: int


@dataclass(frozen=True)
class StopRun:
    """Ask the run to stop (set its cancel event)."""

    job_id: str
    why: StopWhy


@dataclass(frozen=True)
class Finish:
    """Write the run's end: ``state`` with ``reason`` (and the outcome the adapter holds). With a
    ``fallback`` reason, should the outcome not get through, write a failure with that reason instead."""

    slot: int
    job_id: str
    attempt: int
    state: Finished
    reason: str | None
    fallback: str | None = None


@dataclass(frozen=True)
class Release:
    """Give the job back to the queue (running -> queued, in its place)."""

    slot: int
    job_id: str
    attempt: int


@dataclass(frozen=True)
class Leave:
    """Write nothing: the job stays ``running`` for the next start (exclusive store, shutdown), or its
    lease is lost and its outcome dropped (``lost``)."""

    slot: int
    job_id: str
    lost: bool


@dataclass(frozen=True)
class Renew:
    job_id: str
    attempt: int


@dataclass(frozen=True)
class Heartbeat:
    pass


@dataclass(frozen=True)
class Sweep:
    pass


@dataclass(frozen=True)
class Exit:
    """The slot's thread ends (the queue is stopping)."""

    slot: int


Action = Claim | Run | StopRun | Finish | Release | Leave | Renew | Heartbeat | Sweep | Exit
SLOT_ACTIONS = (Claim, Run, Finish, Release, Exit)  # carried out by the slot's own thread


# -- state -------------------------------------------------------------------------------------------------
@dataclass
class SlotState:
    index: int
    state: Literal["idle", "claiming", "running", "writing", "exited"] = "idle"
    due_ms: int = 0  # idle: claim then (a wake may come first); writing: retry the write then
    in_flight: bool = False  # its write was handed out and has not come back yet
    woken: bool = False  # a wake came during its claim: a claim that found nothing is tried again
    backoff_ms: int = 0  # the current backoff after store failures (0: none)
    job_id: str | None = None
    write: Finish | Release | None = None  # the write in flight or waiting for its retry
    failing_since_ms: int | None = None  # when the write first failed
    last_failure: str = ""


@dataclass
class RunState:
    job_id: str
    attempt: int
    slot: int
    lease_deadline_ms: int  # the lease surely ran out by then without a renewal
    renew_due_ms: int
    renewing: bool = False
    stops: set[StopWhy] = field(default_factory=set)


class Lifecycle:
    """``actions = lifecycle.handle(event)``. Not thread-safe: the adapter feeds it under one lock."""

    def __init__(self, rules: Rules, clock: Clock) -> None:
        self.rules = rules
        self._clock = clock
        self.slots = [SlotState(i) for i in range(max(1, rules.max_running))]
        self.runs: dict[str, RunState] = {}
        self.stopping = False
        self._started = False
        self._beating = self._sweeping = False
        self._heartbeat_due = self._sweep_due = 0

    # -- reading the state -----------------------------------------------------------------------------
    def running(self) -> list[str]:
        return list(self.runs)

    def next_due_ms(self) -> int:
        """When the next Tick has something to do (the adapter sleeps until then, or an event)."""
        now = self._clock()
        if not self._started:
            return now + self.rules.poll_ms
        due = [now + self.rules.poll_ms]
        if not self._beating:
            due.append(self._heartbeat_due)
        if not self.rules.exclusive and not self._sweeping:
            due.append(self._sweep_due)
        for s in self.slots:
            if s.state == "idle" or (s.state == "writing" and not s.in_flight):
                due.append(s.due_ms)
        for r in self.runs.values():
            if not r.renewing:
                due.append(r.renew_due_ms)
            if not self.rules.exclusive and "lost" not in r.stops:
                due.append(r.lease_deadline_ms)
        return max(now, min(due))

    # -- the one entry point ---------------------------------------------------------------------------
    def handle(self, event: Event) -> list[Action]:
        now = self._clock()
        out: list[Action] = []
        match event:
            case Start():
                self._started = True
                self._heartbeat_due = now + self.rules.renew_every_ms
                self._sweep_due = now + self.rules.renew_every_ms
                self._beating = True
                out.append(Heartbeat())
                for s in self.slots:
                    out += self._claim(s)
            case Wake():
                for s in self.slots:
                    if s.state == "idle" and s.backoff_ms == 0:
                        out += self._claim(s)
                    elif s.state == "claiming":
                        s.woken = True  # the job may have come just after this claim looked
            case Tick():
                out += self._tick(now)
            case Claimed(slot, job_id, attempt):
                out += self._claimed(self.slots[slot], job_id, attempt, now)
            case NothingQueued(slot):
                s = self.slots[slot]
                s.backoff_ms = 0
                woken, s.woken = s.woken, False
                out += self._idle(s, now if woken else now + self.rules.poll_ms)
                out += self._claim_if_due(s, now)
            case StoreFailed():
                out += self._failed(event, now)
            case StoreDone(op):
                if op == "heartbeat":
                    self._beating = False
                elif op == "sweep":
                    self._sweeping = False
            case Renewed(job_id, status):
                out += self._renewed(job_id, status, now)
            case CancelAsked(job_id):
                run = self.runs.get(job_id)
                if run is not None and "user" not in run.stops:
                    run.stops.add("user")
                    out.append(StopRun(job_id, "user"))
            case RunEnded():
                out += self._ended(event, now)
            case Written(slot, job_id, _landed):
                s = self.slots[slot]
                self.runs.pop(job_id, None)
                s.write, s.job_id, s.failing_since_ms, s.backoff_ms, s.in_flight = None, None, None, 0, False
                out += self._idle(s, now)
                out += self._claim_if_due(s, now)
            case Stop():
                out += self._stop()
        return out

    # -- claims ----------------------------------------------------------------------------------------
    def _claim(self, s: SlotState) -> list[Action]:
        if self.stopping:
            return self._exit(s)
        s.state = "claiming"
        return [Claim(s.index)]

    def _idle(self, s: SlotState, due_ms: int) -> list[Action]:
        if self.stopping:
            return self._exit(s)
        s.state, s.due_ms = "idle", due_ms
        return []

    def _claim_if_due(self, s: SlotState, now: int) -> list[Action]:
        return self._claim(s) if s.state == "idle" and s.due_ms <= now else []

    def _exit(self, s: SlotState) -> list[Action]:
        if s.state == "exited":
            return []
        s.state = "exited"
        return [Exit(s.index)]

    def _claimed(self, s: SlotState, job_id: str, attempt: int, now: int) -> list[Action]:
        s.backoff_ms, s.woken = 0, False
        s.job_id = job_id
        self.runs[job_id] = RunState(
            job_id,
            attempt,
            s.index,
            lease_deadline_ms=now + self.rules.lease_ms,
            renew_due_ms=now + self.rules.renew_every_ms,
        )
        if self.stopping:  # claimed as the queue stopped: it never ran; give it straight back
            return self._write(s, Release(s.index, job_id, attempt))
        s.state = "running"
        return [Run(s.index, job_id, attempt)]

    def _backoff(self, s: SlotState) -> int:
        r = self.rules
        s.backoff_ms = r.backoff_min_ms if s.backoff_ms == 0 else min(r.backoff_max_ms, 2 * s.backoff_ms)
        return s.backoff_ms

    # -- store failures --------------------------------------------------------------------------------
    def _failed(self, event: StoreFailed, now: int) -> list[Action]:
        if event.op == "heartbeat":
            self._beating = False
            return []
        if event.op == "sweep":
            self._sweeping = False
            return []
        if event.op == "renew":
            run = self.runs.get(event.job_id or "")
            if run is None:
                return []
            run.renewing = False
            run.renew_due_ms = now + self._retry_ms()
            return self._lose_if_lapsed(run, now)
        assert event.slot is not None
        s = self.slots[event.slot]
        if event.op == "claim":
            return self._idle(s, now + self._backoff(s))
        # a finish or a release: retried until it lands, or left to the next start while stopping
        s.last_failure = event.message
        if s.failing_since_ms is None:
            s.failing_since_ms = now
        s.in_flight = False
        if self.stopping:
            if s.job_id is not None:
                self.runs.pop(s.job_id, None)
            s.write = None
            return self._exit(s)
        s.state, s.due_ms = "writing", now + self._backoff(s)
        return []

    def _retry_ms(self) -> int:
        return min(self.rules.renew_every_ms, self.rules.backoff_max_ms)

    def _lose_if_lapsed(self, run: RunState, now: int) -> list[Action]:
        """Shared store: a lease not renewed for its whole length may be another coordinator's now."""
        if self.rules.exclusive or "lost" in run.stops or now < run.lease_deadline_ms:
            return []
        run.stops.add("lost")
        return [StopRun(run.job_id, "lost")]

    # -- leases ----------------------------------------------------------------------------------------
    def _renewed(self, job_id: str, status: str, now: int) -> list[Action]:
        run = self.runs.get(job_id)
        if run is None:
            return []
        run.renewing = False
        if status == "lost":
            if "lost" in run.stops or (self.stopping and "shutdown" in run.stops):
                return []  # while stopping, the job given back is no loss
            run.stops.add("lost")
            return [StopRun(job_id, "lost")]
        run.lease_deadline_ms = now + self.rules.lease_ms
        run.renew_due_ms = now + self.rules.renew_every_ms
        if status == "cancel" and "user" not in run.stops:
            run.stops.add("user")
            return [StopRun(job_id, "user")]
        return []

    def _tick(self, now: int) -> list[Action]:
        out: list[Action] = []
        for s in self.slots:
            if s.state == "idle" and s.due_ms <= now:
                out += self._claim(s)
            elif s.state == "writing" and s.write is not None and not s.in_flight and s.due_ms <= now:
                out += self._write(s, s.write, retry=True, now=now)
        for run in self.runs.values():
            if "lost" in run.stops:
                continue
            if not run.renewing and run.renew_due_ms <= now:
                run.renewing = True
                out.append(Renew(run.job_id, run.attempt))
            out += self._lose_if_lapsed(run, now)
        if not self._beating and self._heartbeat_due <= now:
            self._beating = True
            self._heartbeat_due = now + self.rules.renew_every_ms
            out.append(Heartbeat())
        if not self.rules.exclusive and not self._sweeping and self._sweep_due <= now:
            self._sweeping = True
            self._sweep_due = now + self.rules.renew_every_ms
            out.append(Sweep())
        return out

    # -- the end of a run ------------------------------------------------------------------------------
    def _ended(self, event: RunEnded, now: int) -> list[Action]:
        s = self.slots[event.slot]
        run = self.runs.get(event.job_id)
        stops = run.stops if run is not None else set()
        attempt = run.attempt if run is not None else 0
        if "lost" in stops:
            self.runs.pop(event.job_id, None)
            s.job_id = None
            return [Leave(s.index, event.job_id, lost=True), *self._idle(s, now), *self._claim_if_due(s, now)]
        if "shutdown" in stops and "user" not in stops and event.status != "succeeded":
            if self.rules.exclusive:
                self.runs.pop(event.job_id, None)
                s.job_id = None
                return [Leave(s.index, event.job_id, lost=False), *self._exit(s)]
            return self._write(s, Release(s.index, event.job_id, attempt))
        state, reason = event.status, event.reason
        if "user" in stops and state != "succeeded":
            state, reason = "cancelled", reason or CANCELLED_REASON
        elif state == "failed" and not reason:
            reason = NO_REASON
        return self._write(s, Finish(s.index, event.job_id, attempt, state, reason))

    def _write(
        self, s: SlotState, write: Finish | Release, *, retry: bool = False, now: int = 0
    ) -> list[Action]:
        s.state, s.write, s.in_flight = "writing", write, True
        if (
            retry
            and isinstance(write, Finish)
            and s.failing_since_ms is not None
            and now - s.failing_since_ms >= self.rules.fallback_after_ms
        ):
            fallback = (
                f"its result could not be stored for {(now - s.failing_since_ms) / 1000:.0f} s: "
                f"{s.last_failure}; submit it again"
            )
            return [Finish(write.slot, write.job_id, write.attempt, write.state, write.reason, fallback)]
        return [write]

    # -- stop ------------------------------------------------------------------------------------------
    def _stop(self) -> list[Action]:
        self.stopping = True
        out: list[Action] = []
        for run in self.runs.values():
            if "shutdown" not in run.stops:
                run.stops.add("shutdown")
                out.append(StopRun(run.job_id, "shutdown"))
        for s in self.slots:
            if s.state == "idle":
                out += self._exit(s)
            elif s.state == "writing" and s.write is not None and not s.in_flight:  # a retry: now
                out += self._write(s, s.write)
        return out
