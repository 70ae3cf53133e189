"""The worker pool's dispatch rules, with no I/O: typed events in, actions out (the way h11 splits HTTP).

:class:`Dispatcher` holds the workers, the evaluations (tasks) and the jobs, and decides; the Zenoh adapter
(``services/bus/pool.py``) turns liveliness samples, replies and the end of queries into events, feeds them
in and carries out the actions that come back: send an evaluation or a ``hello`` to a worker, settle a
task's future. Time is a clock in milliseconds handed in, so every rule is unit-tested with a fake one:

- Least-loaded dispatch with at most ``per_slot`` evaluations in flight per worker concurrency slot (two
  in flight hide the round trip: measured 4 ms -> 0.3 ms of overhead per evaluation).
- An evaluation whose query ends without a reply (worker killed, link lost, timeout) or whose worker's
  token disappeared ``lost_grace_ms`` ago is sent again, to a worker that has not had it while there is
  one; the first result wins and later ones count as duplicates. After ``max_attempts`` losses it fails
  with :class:`EvaluationLost`. A worker that answers "draining" never started it: not a loss.
- With no live worker for ``no_worker_grace_ms`` the waiting evaluations fail with
  :class:`WorkersUnavailable`, whose message says how to start one: a job never hangs on dead workers.
- A domain package's evaluations go only to workers that serve the package (their ``hello`` says so);
  when none does for the grace period they fail with a message naming the package.
"""

from __future__ import annotations

import contextlib
import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from services.bus import codec
from services.planner.evaluation import EvalResult, EvaluatorUnavailable

log = logging.getLogger("etamp.bus.pool")

Clock = Callable[[], int]  # monotonic time in milliseconds


class PoolError(RuntimeError):
    """A system failure of the pool (not a stream failure, which is an ``EvalResult`` with ``ok=False``)."""


class WorkersUnavailable(PoolError, EvaluatorUnavailable):
    pass


class EvaluationLost(PoolError):
    pass


class EvaluationError(PoolError, EvaluatorUnavailable):
    """The workers cannot evaluate this request at all (the scene does not build, a stream broke its
    contract): the search ends with this message rather than searching on around it."""


class PoolClosed(PoolError):
    pass


@dataclass(frozen=True)
class Rules:
    """The pool's settings (durations in milliseconds); ``deployment`` and ``connect_hint`` go into the
    messages that say how to start a worker."""

    deployment: str = "default"
    connect_hint: str = "tcp/<router>:7447"
    request_timeout_ms: int = 60_000
    no_worker_grace_ms: int = 10_000
    per_slot: int = 2
    max_attempts: int = 3
    lost_grace_ms: int = 5_000  # backstop: the query of a vanished worker's evaluation normally ends first
    refresh_ms: int = 5_000  # how often a worker is asked for its hello (load, memory)
    hello_retry_ms: int = 1_000  # ... while it has not answered one yet, or is suspect
    timeout_slack_ms: int = 2_000  # past the request timeout Zenoh's own timeout has surely fired
    forget_ms: int = 300_000  # workers that left this long ago are forgotten

    def __post_init__(self) -> None:
        object.__setattr__(self, "per_slot", max(1, self.per_slot))
        object.__setattr__(self, "max_attempts", max(1, self.max_attempts))


# -- events ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WorkerJoined:
    """A worker's liveliness token appeared."""

    wid: str


@dataclass(frozen=True)
class WorkerLeft:
    """A worker's liveliness token disappeared."""

    wid: str


@dataclass(frozen=True)
class HelloAnswered:
    wid: str
    concurrency: int
    packages: tuple[str, ...] = ()
    info: dict[str, Any] = field(default_factory=dict)  # the whole hello (host, pid, rss_mb, worlds, ...)


@dataclass(frozen=True)
class JobOpened:
    job_id: str
    package: str | None = None  # a domain package's job: only workers that serve it get its evaluations


@dataclass(frozen=True)
class JobClosed:
    job_id: str


@dataclass(frozen=True)
class Submitted:
    tid: str
    job_id: str
    stream: str
    payload: bytes  # the encoded request, sent as is


@dataclass(frozen=True)
class Cancelled:
    """The caller cancelled the task's future: drop it if it has not been sent yet."""

    tid: str


@dataclass(frozen=True)
class ResultArrived:
    tid: str
    attempt: int
    wid: str
    result: EvalResult


@dataclass(frozen=True)
class Refused:
    """The worker answered with an error (``code``: one of the codec's error codes)."""

    tid: str
    attempt: int
    wid: str
    code: str
    reason: str


@dataclass(frozen=True)
class QueryEnded:
    """The query of one dispatch ended (after its reply, or without one)."""

    tid: str
    attempt: int
    wid: str


@dataclass(frozen=True)
class SendFailed:
    tid: str
    attempt: int
    wid: str
    reason: str


@dataclass(frozen=True)
class Tick:
    """Time passed: check the timers (lost workers, timeouts, greetings, the grace periods)."""


@dataclass(frozen=True)
class Shutdown:
    """The pool closes: every outstanding task fails."""


Event = (
    WorkerJoined
    | WorkerLeft
    | HelloAnswered
    | JobOpened
    | JobClosed
    | Submitted
    | Cancelled
    | ResultArrived
    | Refused
    | QueryEnded
    | SendFailed
    | Tick
    | Shutdown
)


# -- actions -----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SendEvaluation:
    tid: str
    attempt: int
    wid: str
    payload: bytes


@dataclass(frozen=True)
class SendHello:
    wid: str


@dataclass(frozen=True)
class Settle:
    """Resolve the task's future with ``result``, or fail it with ``error``."""

    tid: str
    result: EvalResult | None = None
    error: BaseException | None = None


Action = SendEvaluation | SendHello | Settle


# -- state -------------------------------------------------------------------------------------------------
@dataclass
class WorkerState:
    wid: str
    joined_ms: int
    alive: bool = True
    draining: bool = False
    suspect: bool = False  # a query to it ended without a reply: no work until it answers a hello again
    concurrency: int = 1
    packages: tuple[str, ...] = ()
    info: dict[str, Any] | None = None  # its last hello
    in_flight: dict[tuple[str, int], int] = field(default_factory=dict)  # (task, attempt) -> sent at
    dispatched: int = 0
    completed: int = 0
    lost: int = 0  # evaluations re-dispatched away from this worker
    timeouts: int = 0
    errors: int = 0
    busy_s: float = 0.0
    left_ms: int | None = None
    hello_sent_ms: int = 0


@dataclass(eq=False)
class TaskState:
    tid: str
    job_id: str
    package: str | None
    stream: str
    payload: bytes
    created_ms: int
    attempt: int = 0  # id of the current dispatch
    losses: int = 0
    worker: str | None = None
    sent_ms: int = 0
    orphaned_ms: int | None = None  # its worker's token vanished at this time
    cancelled: bool = False
    tried: list[str] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)


@dataclass
class JobState:
    package: str | None
    outstanding: set[str] = field(default_factory=set)


COUNTERS = (
    "submitted",
    "dispatched",
    "completed",
    "stream_failures",
    "redispatched",
    "timeouts",
    "duplicates",
    "errors",
    "failed",
)


class Dispatcher:
    """``actions = dispatcher.handle(event)``: apply one event, then send what can be sent.

    Not thread-safe: one thread feeds it (the adapter's), and readers of its state take the adapter's lock.
    """

    def __init__(self, rules: Rules, clock: Clock) -> None:
        self.rules = rules
        self._clock = clock
        self.workers: dict[str, WorkerState] = {}
        self.tasks: dict[str, TaskState] = {}
        self.pending: deque[TaskState] = deque()
        self.jobs: dict[str, JobState] = {}
        self.counts: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._no_workers_since: int | None = clock()
        self._out: list[Action] = []

    # -- the one entry point ---------------------------------------------------------------------------
    def handle(self, event: Event) -> list[Action]:
        now = self._clock()
        self._apply(event, now)
        if not isinstance(event, Shutdown):
            self._dispatch(now)
        return self.take_actions()

    def take_actions(self) -> list[Action]:
        """The actions decided so far (``handle`` returns them; after an exception in it, fetch them here)."""
        out, self._out = self._out, []
        return out

    # -- reading the state -----------------------------------------------------------------------------
    def usable(self, w: WorkerState) -> bool:
        return w.alive and not w.draining and not w.suspect

    @staticmethod
    def serves(w: WorkerState, package: str | None) -> bool:
        return package is None or package in w.packages

    def capacity_for(self, package: str | None) -> int:
        """Evaluation slots of the workers that can serve a job (of ``package``,
        or of the built-in families)."""
        return max(
            1,
            sum(
                w.concurrency * self.rules.per_slot
                for w in self.workers.values()
                if self.usable(w) and self.serves(w, package)
            ),
        )

    def ready(self) -> list[str]:
        """Workers that can take work and have answered ``hello``."""
        return sorted(w.wid for w in self.workers.values() if self.usable(w) and w.info is not None)

    def stats(self) -> dict[str, Any]:
        alive = [w for w in self.workers.values() if w.alive]
        return {
            **self.counts,
            "pending": len(self.pending),
            "outstanding": len(self.tasks),
            "in_flight": sum(len(w.in_flight) for w in self.workers.values()),
            "workers_alive": len(alive),
            "workers_known": len(self.workers),
            "slots": sum(w.concurrency for w in alive),
            "jobs": len(self.jobs),
            "per_worker_completed": {w.wid: w.completed for w in self.workers.values()},
        }

    # -- events ----------------------------------------------------------------------------------------
    def _apply(self, event: Event, now: int) -> None:
        match event:
            case Submitted():
                self._submitted(event, now)
            case ResultArrived():
                self._result(event)
            case Refused():
                self._refused(event)
            case QueryEnded():
                self._query_ended(event, now)
            case SendFailed():
                w = self.workers.get(event.wid)
                if w is not None:
                    w.in_flight.pop((event.tid, event.attempt), None)
                task = self.tasks.get(event.tid)
                if task is not None and task.attempt == event.attempt:
                    self._lose(task, f"could not send to {event.wid}: {event.reason}")
            case WorkerJoined():
                self._joined(event.wid, now)
            case WorkerLeft():
                self._left(event.wid, now)
            case HelloAnswered():
                w = self.workers.get(event.wid)
                if w is not None:
                    w.info, w.concurrency, w.packages = (
                        dict(event.info),
                        event.concurrency,
                        tuple(event.packages),
                    )
                    w.suspect = False
            case Cancelled():
                task = self.tasks.get(event.tid)
                if task is not None:
                    task.cancelled = (
                        True  # dropped when it comes up for dispatch (no O(n) search of the queue)
                    )
            case JobOpened():
                self.jobs[event.job_id] = JobState(event.package)
            case JobClosed():
                job = self.jobs.pop(event.job_id, None)
                if job is not None:
                    for tid in list(job.outstanding):
                        task = self.tasks.get(tid)
                        if task is not None:
                            self._finish(task, error=PoolClosed(f"job {event.job_id} was closed"))
            case Tick():
                self._timers(now)
            case Shutdown():
                for task in list(self.tasks.values()):
                    self._finish(task, error=PoolClosed("the worker pool was closed"))

    def _submitted(self, ev: Submitted, now: int) -> None:
        job = self.jobs.get(ev.job_id)
        if job is None:
            self._out.append(Settle(ev.tid, error=PoolClosed(f"job {ev.job_id} is closed")))
            return
        self.counts["submitted"] += 1
        task = TaskState(ev.tid, ev.job_id, job.package, ev.stream, ev.payload, created_ms=now)
        self.tasks[task.tid] = task
        job.outstanding.add(task.tid)
        self.pending.append(task)

    def _joined(self, wid: str, now: int) -> None:
        w = self.workers.get(wid)
        if w is None or not w.alive:
            w = self.workers[wid] = WorkerState(wid, joined_ms=now)
            log.info("worker %s joined deployment %s", wid, self.rules.deployment)
            self._hello(w, now)
        self._no_workers_since = None

    def _left(self, wid: str, now: int) -> None:
        w = self.workers.get(wid)
        if w is None or not w.alive:
            return
        w.alive, w.left_ms = False, now
        log.info(
            "worker %s left deployment %s with %d in flight", wid, self.rules.deployment, len(w.in_flight)
        )
        for tid, attempt in list(w.in_flight):
            task = self.tasks.get(tid)
            if task is not None and task.attempt == attempt and task.worker == wid:
                # Its query ends by itself when the worker is gone (SIGKILL: ms; lease expiry: ~2 s) and
                # the task is re-sent then; a draining worker still answers. lost_grace_ms is only the
                # backstop.
                task.orphaned_ms = now
        if not any(x.alive for x in self.workers.values()):
            self._no_workers_since = now

    def _result(self, ev: ResultArrived) -> None:
        task = self.tasks.get(ev.tid)
        if task is None:
            self.counts["duplicates"] += 1
            return
        result = ev.result
        result.worker = result.worker or ev.wid
        w = self.workers.get(ev.wid)
        if w is not None:
            w.completed += 1
            w.busy_s += result.elapsed_s
            w.in_flight.pop((ev.tid, ev.attempt), None)
        self.counts["completed"] += 1
        if not result.ok:
            self.counts["stream_failures"] += 1
        self._finish(task, result=result)  # the first result wins, whichever dispatch it answers

    def _refused(self, ev: Refused) -> None:
        task = self.tasks.get(ev.tid)
        if task is None:
            return
        w = self.workers.get(ev.wid)
        self.counts["errors"] += 1
        if w is not None:
            w.errors += 1
            w.in_flight.pop((ev.tid, ev.attempt), None)
        if ev.attempt != task.attempt:
            return  # an old dispatch; the current one decides
        if ev.code == codec.DRAINING:
            if w is not None:
                w.draining = True
            task.worker = None
            task.attempt += 1  # the old query's end no longer counts
            self.pending.appendleft(task)  # not a loss: the worker never started it
        elif ev.code in (codec.SCENE, codec.BACKEND):
            self._finish(task, error=EvaluationError(ev.reason))
        else:  # malformed / version / unknown type: this worker cannot speak to us; try another
            if w is not None and ev.code == codec.VERSION_MISMATCH:
                w.draining = True  # never send it more work
            self._lose(task, f"{ev.wid} rejected the request ({ev.code}): {ev.reason}")

    def _query_ended(self, ev: QueryEnded, now: int) -> None:
        w = self.workers.get(ev.wid)
        sent = w.in_flight.pop((ev.tid, ev.attempt), None) if w is not None else None
        task = self.tasks.get(ev.tid)
        if task is None or task.attempt != ev.attempt or task.worker != ev.wid:
            return
        # the query ended without a result: the worker died, the link broke, or it timed out
        elapsed_ms = now - (sent if sent is not None else task.sent_ms)
        if w is not None and w.alive and elapsed_ms >= self.rules.request_timeout_ms * 0.95:
            w.timeouts += 1
            self.counts["timeouts"] += 1
            reason = f"{ev.wid} timed out after {elapsed_ms / 1000:.1f} s"
        elif w is not None and not w.alive:
            reason = f"{ev.wid} died"
        else:
            reason = f"{ev.wid} ended the query without a reply (crashed, exited or lost its link)"
            if w is not None:  # probably dying (its token goes next): send it nothing until it answers
                w.suspect = True
                self._hello(w, now)
        if w is not None:
            w.lost += 1
        self._lose(task, reason)

    # -- decisions -------------------------------------------------------------------------------------
    def _dispatch(self, now: int) -> None:
        if not self.pending:
            return
        usable = [w for w in self.workers.values() if self.usable(w)]
        per_slot = self.rules.per_slot
        waiting: list[TaskState] = []  # re-sent tasks whose untried workers are all busy right now
        while self.pending:
            free = [w for w in usable if len(w.in_flight) < w.concurrency * per_slot]
            if not free:
                break
            task = self.pending.popleft()
            if task.cancelled:
                self._drop(task, queued=False)  # already popped
                continue
            able = [w for w in usable if self.serves(w, task.package)]
            fits = [w for w in free if self.serves(w, task.package)]
            # a lost task goes to a worker that has not had it, unless every live worker has
            if task.tried and any(w.wid not in task.tried for w in able):
                choice = [w for w in fits if w.wid not in task.tried]
            else:
                choice = fits
            if not choice:
                waiting.append(task)
                continue
            self._send(task, min(choice, key=lambda x: (len(x.in_flight) / x.concurrency, x.dispatched)), now)
        self.pending.extendleft(reversed(waiting))

    def _send(self, task: TaskState, w: WorkerState, now: int) -> None:
        task.attempt += 1
        task.worker, task.sent_ms, task.orphaned_ms = w.wid, now, None
        task.tried.append(w.wid)
        w.in_flight[(task.tid, task.attempt)] = now
        w.dispatched += 1
        self.counts["dispatched"] += 1
        self._out.append(SendEvaluation(task.tid, task.attempt, w.wid, task.payload))

    def _hello(self, w: WorkerState, now: int) -> None:
        w.hello_sent_ms = now
        self._out.append(SendHello(w.wid))

    def _lose(self, task: TaskState, reason: str) -> None:
        """Send a task again unless it has been lost too often."""
        task.reasons.append(reason)
        task.losses += 1
        task.worker = None
        task.attempt += 1
        if task.losses >= self.rules.max_attempts:
            self._finish(
                task,
                error=EvaluationLost(
                    f"evaluation of stream {task.stream!r} was lost {task.losses} times: "
                    f"{'; '.join(task.reasons)}"
                ),
            )
            return
        self.counts["redispatched"] += 1
        log.info("re-dispatching %s (%s)", task.tid, reason)
        self.pending.appendleft(task)

    def _timers(self, now: int) -> None:
        r = self.rules
        for task in list(self.tasks.values()):
            if task.worker is None:
                continue
            if task.orphaned_ms is not None and now - task.orphaned_ms >= r.lost_grace_ms:
                w = self.workers.get(task.worker)
                if w is not None:
                    w.lost += 1
                self._lose(task, f"{task.worker} left the deployment")
            elif (
                now - task.sent_ms > r.request_timeout_ms + r.timeout_slack_ms
            ):  # Zenoh's timeout never fired
                self._lose(task, f"{task.worker} timed out after {(now - task.sent_ms) / 1000:.1f} s")
        for w in self.workers.values():  # greet new workers; refresh the others' load and memory now and then
            if w.alive and now - w.hello_sent_ms > (
                r.hello_retry_ms if w.info is None or w.suspect else r.refresh_ms
            ):
                self._hello(w, now)
        for wid in [
            w.wid
            for w in self.workers.values()
            if not w.alive and w.left_ms is not None and now - w.left_ms > r.forget_ms
        ]:
            del self.workers[wid]
        if (
            self._no_workers_since is not None
            and self.tasks
            and now - self._no_workers_since >= r.no_worker_grace_ms
        ):
            reason = (
                f"no live workers in deployment {r.deployment!r} for {r.no_worker_grace_ms / 1000:g} s: "
                f"start `etamp worker --connect {r.connect_hint} --deployment {r.deployment}`"
            )
            for task in list(self.tasks.values()):
                if task.worker is None:
                    self._finish(task, error=WorkersUnavailable(reason))
        self._fail_unserved(now)

    def _fail_unserved(self, now: int) -> None:
        """A domain package's evaluations that no live worker serves fail after the grace period,
        saying so."""
        r = self.rules
        unserved: dict[str, bool] = {}
        for task in list(self.tasks.values()):
            package = task.package
            if package is None or task.worker is not None or now - task.created_ms < r.no_worker_grace_ms:
                continue
            if package not in unserved:
                unserved[package] = not any(
                    self.usable(w) and self.serves(w, package) for w in self.workers.values()
                )
            if unserved[package]:
                self._finish(
                    task,
                    error=WorkersUnavailable(
                        f"no live worker of deployment {r.deployment!r} serves domain package {package!r}: "
                        f"start `etamp worker --connect {r.connect_hint} --deployment {r.deployment} "
                        f"--package {package}`"
                    ),
                )

    def _finish(
        self, task: TaskState, result: EvalResult | None = None, error: BaseException | None = None
    ) -> None:
        self._drop(task)
        if error is not None:
            self.counts["failed"] += 1
        self._out.append(Settle(task.tid, result, error))

    def _drop(self, task: TaskState, *, queued: bool = True) -> None:
        self.tasks.pop(task.tid, None)
        job = self.jobs.get(task.job_id)
        if job is not None:
            job.outstanding.discard(task.tid)
        if queued and task.worker is None:  # only undispatched tasks can sit in the queue
            with contextlib.suppress(ValueError):
                self.pending.remove(task)
