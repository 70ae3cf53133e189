"""The worker pool's dispatch rules, with no I/O: typed events in, actions out (the way h11 splits HTTP).

:class:`Dispatcher` holds the workers, the evaluations (tasks) and the jobs, and decides; the Zenoh adapter
(``services/bus/pool.py``) turns liveliness samples and the workers' messages into events, feeds them in and
carries out the actions that come back: send a batch or a ``hello`` to a worker, settle a task's future.
Time is a clock in milliseconds handed in, so every rule is unit-tested with a fake one:

- A worker gets work only once it answered a ``hello`` in this wire protocol version; one that speaks
  another is never sent work, and the message that fails its evaluations names it.
- Least-loaded dispatch with at most ``per_slot`` evaluations in flight per worker concurrency slot. The
  evaluations that go to one worker in one round travel in one batch (``SendBatch``): when several of its
  slots free at once (results arriving together, a burst of submissions) they share one message.
- World states are content-addressed: each worker is sent a state once; later requests name its digest.
  The dispatcher mirrors each worker's cache of states (an LRU of the size its hello gives, updated in the
  order the batches are sent, as the worker updates its own in the order it reads them), and a worker that
  lacks a state anyway (restarted) says so: the request goes again with the state, which is not a loss.
- A batch is lost whole or in part: when its worker's token disappears without a draining notice (killed,
  link lost), or when an evaluation is not answered within ``per_slot`` request timeouts, the evaluations
  not answered yet go again, each to a worker that has not had it while there is one; the first result wins
  and later ones count as duplicates (an answer from a worker that was never sent the task is ignored).
  After ``max_attempts`` losses it fails with :class:`EvaluationLost`.
  A worker that announced it drains keeps its evaluations (it answers them) for ``lost_grace_ms``; an
  evaluation it refuses as "draining" never started: not a loss.
- With no live worker for ``no_worker_grace_ms`` (by default twice the workers' router grace, so a router
  outage they ride out fails nothing) the waiting evaluations fail with :class:`WorkersUnavailable`,
  whose message says how to start one: a job never hangs on dead workers.
- A domain package's evaluations go only to workers that serve the package (their ``hello`` says so);
  when none does for the grace period they fail with a message naming the package.
- A worker that left is listed for ``forget_ms``, then forgotten.
"""

from __future__ import annotations

import contextlib
import heapq
import logging
from collections import OrderedDict, deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from services.bus import codec
from services.planner.evaluation import EvalResult, EvaluatorUnavailable

log = logging.getLogger("etamp.bus.pool")

Clock = Callable[[], int]  # monotonic time in milliseconds

DEFAULT_ROUTER_GRACE_S = 30.0  # how long a worker waits for its router before it exits (etamp worker)
DEFAULT_NO_WORKER_GRACE_S = 2 * DEFAULT_ROUTER_GRACE_S  # an outage the workers ride out, and their restart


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


@dataclass(slots=True)
class Rules:
    """The pool's settings (durations in milliseconds); ``deployment`` and ``connect_hint`` go into the
    messages that say how to start a worker."""

    deployment: str = "default"
    connect_hint: str = "tcp/<router>:7447"
    request_timeout_ms: int = 60_000  # one evaluation; one in flight may wait behind per_slot - 1 others
    no_worker_grace_ms: int = round(DEFAULT_NO_WORKER_GRACE_S * 1000)
    per_slot: int = 2
    max_attempts: int = 3
    lost_grace_ms: int = 15_000  # a draining worker's held evaluations (it finishes them within 10 s)
    refresh_ms: int = 5_000  # how often a worker is asked for its hello (load, memory)
    hello_retry_ms: int = 1_000  # ... while it has not answered one yet, or is suspect
    forget_ms: int = 10_000  # a worker that left is listed this long, then forgotten
    max_batch: int = 256  # evaluations in one message
    max_batch_bytes: int = 4 * 1024 * 1024  # and their size (items and states; the hard limit is 16 MiB)
    max_states: int = 4096  # states mirrored per worker, whatever larger cache a worker claims
    max_state_misses: int = 3  # a worker that keeps losing states: a loss

    def __post_init__(self) -> None:
        object.__setattr__(self, "per_slot", max(1, self.per_slot))
        object.__setattr__(self, "max_attempts", max(1, self.max_attempts))
        object.__setattr__(self, "max_batch", max(1, self.max_batch))


StateRef = tuple[str, bytes]  # (digest, packed state)


# -- events ------------------------------------------------------------------------------------------------
@dataclass(slots=True)
class WorkerJoined:
    """A worker's liveliness token appeared."""

    wid: str


@dataclass(slots=True)
class WorkerLeft:
    """A worker's liveliness token disappeared."""

    wid: str


@dataclass(slots=True)
class HelloAnswered:
    wid: str
    concurrency: int
    packages: tuple[str, ...] = ()
    info: dict[str, Any] = field(default_factory=dict)  # the whole hello (host, pid, rss_mb, worlds, ...)
    states: int = 0  # its cache of world states


@dataclass(slots=True)
class WorkerIncompatible:
    """Its hello was answered in another wire protocol version (an older or newer etamp)."""

    wid: str
    reason: str


@dataclass(slots=True)
class WorkerDraining:
    """The worker announced a graceful stop: it answers what it holds, takes nothing new."""

    wid: str


@dataclass(slots=True)
class JobOpened:
    job_id: str
    package: str | None = None  # a domain package's job: only workers that serve it get its evaluations


@dataclass(slots=True)
class JobClosed:
    job_id: str


@dataclass(slots=True)
class Submitted:
    tid: int
    job_id: str
    stream: str
    payload: bytes  # the encoded evaluation (codec.eval_item), sent as is
    state: StateRef | None = None  # the world state it names, sent along where the worker lacks it


@dataclass(slots=True)
class Cancelled:
    """The caller cancelled the task's future: drop it if it has not been sent yet."""

    tid: int


@dataclass(slots=True)
class ResultArrived:
    tid: int
    attempt: int
    wid: str
    result: EvalResult


@dataclass(slots=True)
class Refused:
    """The worker would not evaluate one item (``code``: one of the codec's error codes)."""

    tid: int
    attempt: int
    wid: str
    code: str
    reason: str


@dataclass(slots=True)
class BatchRefused:
    """The worker could not read a batch at all: none of its evaluations started."""

    bid: int
    wid: str
    code: str
    reason: str


@dataclass(slots=True)
class SendFailed:
    """A batch could not be sent (the session is closing)."""

    bid: int
    wid: str
    reason: str


@dataclass(slots=True)
class Tick:
    """Time passed: check the timers (lost workers, timeouts, greetings, the grace periods)."""


@dataclass(slots=True)
class Shutdown:
    """The pool closes: every outstanding task fails."""


Event = (
    WorkerJoined
    | WorkerLeft
    | HelloAnswered
    | WorkerIncompatible
    | WorkerDraining
    | JobOpened
    | JobClosed
    | Submitted
    | Cancelled
    | ResultArrived
    | Refused
    | BatchRefused
    | SendFailed
    | Tick
    | Shutdown
)


# -- actions -----------------------------------------------------------------------------------------------
@dataclass(slots=True)
class SendBatch:
    """Send ``items`` ((task, attempt, payload), in order) to a worker in one message, with the ``states``
    it does not hold yet."""

    wid: str
    bid: int
    items: tuple[tuple[int, int, bytes], ...]
    states: tuple[StateRef, ...] = ()


@dataclass(slots=True)
class SendHello:
    wid: str


@dataclass(slots=True)
class Settle:
    """Resolve the task's future with ``result``, or fail it with ``error``."""

    tid: int
    result: EvalResult | None = None
    error: BaseException | None = None


Action = SendBatch | SendHello | Settle


# -- state -------------------------------------------------------------------------------------------------
@dataclass(slots=True)
class WorkerState:
    wid: str
    joined_ms: int
    alive: bool = True
    draining: bool = False
    suspect: bool = False  # an evaluation timed out: no work until it answers a hello again
    incompatible: str | None = None  # why it cannot be spoken to (another wire protocol version)
    concurrency: int = 1
    packages: tuple[str, ...] = ()
    info: dict[str, Any] | None = None  # its last hello
    in_flight: dict[tuple[int, int], int] = field(default_factory=dict)  # (task, attempt) -> sent at
    states: OrderedDict[str, None] = field(default_factory=OrderedDict)  # the digests it holds
    state_capacity: int = 0
    dispatched: int = 0
    completed: int = 0
    lost: int = 0  # evaluations re-dispatched away from this worker
    timeouts: int = 0
    errors: int = 0
    busy_s: float = 0.0
    left_ms: int | None = None
    hello_sent_ms: int = 0
    version: int = 0  # bumped on every change of its load or usability: older heap entries are stale


@dataclass(eq=False, slots=True)
class TaskState:
    tid: int
    job_id: str
    package: str | None
    stream: str
    payload: bytes
    state: StateRef | None
    created_ms: int
    attempt: int = 0  # id of the current dispatch
    losses: int = 0
    state_misses: int = 0
    worker: str | None = None
    bid: int | None = None
    sent_ms: int = 0
    orphaned_ms: int | None = None  # its draining worker's token vanished at this time
    cancelled: bool = False
    tried: list[str] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)


@dataclass
class JobState:
    package: str | None
    outstanding: set[int] = field(default_factory=set)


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
    "batches",
    "states_sent",
    "state_misses",
)


class Dispatcher:
    """``actions = dispatcher.handle(event)``: apply one event, then send what can be sent;
    ``handle_all(events)`` applies several and dispatches once (what the adapter does per wake-up).

    Not thread-safe: one thread feeds it (the adapter's), and readers of its state take the adapter's lock.
    """

    def __init__(self, rules: Rules, clock: Clock) -> None:
        self.rules = rules
        self._clock = clock
        self.workers: dict[str, WorkerState] = {}
        self.tasks: dict[int, TaskState] = {}
        self.pending: deque[TaskState] = deque()
        self.jobs: dict[str, JobState] = {}
        self.batches: dict[int, tuple[str, set[int]]] = {}  # batch -> (worker, tasks still unanswered)
        self.counts: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._no_workers_since: int | None = clock()
        self._next_bid = 1
        self._out: list[Action] = []
        # free workers, least loaded first: (load, dispatched, worker, version); an entry whose version is
        # not its worker's any more is stale and dropped when it comes to the top (O(log n) per change)
        self._free: list[tuple[float, int, str, int]] = []

    # -- the entry points ------------------------------------------------------------------------------
    def handle(self, event: Event) -> list[Action]:
        return self.handle_all((event,))

    def handle_all(self, events: Iterable[Event]) -> list[Action]:
        now = self._clock()
        shutdown = False
        for event in events:
            self._apply(event, now)
            shutdown = shutdown or isinstance(event, Shutdown)
        if not shutdown:
            self._dispatch(now)
        return self.take_actions()

    def take_actions(self) -> list[Action]:
        """The actions decided so far (``handle`` returns them; after an exception in it, fetch them here)."""
        out, self._out = self._out, []
        return out

    # -- reading the state -----------------------------------------------------------------------------
    @staticmethod
    def usable(w: WorkerState) -> bool:
        return w.alive and w.info is not None and not w.draining and not w.suspect and w.incompatible is None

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
        """Workers that can take work (they answered ``hello`` in this protocol version)."""
        return sorted(w.wid for w in self.workers.values() if self.usable(w))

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
            case BatchRefused():
                self._batch_lost(
                    event.bid, event.wid, f"{event.wid} could not read the batch: {event.reason}"
                )
                w = self.workers.get(event.wid)
                if w is not None:
                    w.errors += 1
                    if event.code == codec.VERSION_MISMATCH:
                        w.incompatible = event.reason
                        self._presence(now)
                    self._touch(w)
            case SendFailed():
                self._batch_lost(event.bid, event.wid, f"could not send to {event.wid}: {event.reason}")
            case WorkerJoined():
                self._joined(event.wid, now)
            case WorkerLeft():
                self._left(event.wid, now)
            case HelloAnswered():
                w = self.workers.get(event.wid)
                if w is not None and w.alive:
                    w.info, w.concurrency, w.packages = dict(event.info), event.concurrency, event.packages
                    w.state_capacity = min(event.states, self.rules.max_states)
                    w.suspect = False
                    w.draining = bool(event.info.get("draining", False)) or w.draining
                    self._presence(now)
                    self._touch(w)
            case WorkerIncompatible():
                w = self.workers.get(event.wid)
                if w is not None and w.incompatible is None:
                    log.error("worker %s cannot be used: %s", event.wid, event.reason)
                    w.incompatible = event.reason
                    self._presence(now)
                    self._touch(w)
            case WorkerDraining():
                w = self.workers.get(event.wid)
                if w is not None:
                    w.draining = True
                    self._touch(w)
            case Cancelled():
                task = self.tasks.get(event.tid)
                if task is not None:
                    task.cancelled = True  # dropped when it comes up for dispatch (no O(n) search)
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
        task = TaskState(ev.tid, ev.job_id, job.package, ev.stream, ev.payload, ev.state, created_ms=now)
        self.tasks[task.tid] = task
        job.outstanding.add(task.tid)
        self.pending.append(task)

    def _joined(self, wid: str, now: int) -> None:
        w = self.workers.get(wid)
        if w is None or not w.alive:
            w = self.workers[wid] = WorkerState(wid, joined_ms=now)
            log.info("worker %s joined deployment %s", wid, self.rules.deployment)
            self._hello(w, now)
            self._presence(now)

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
            if task is None or task.attempt != attempt or task.worker != wid:
                w.in_flight.pop((tid, attempt))  # answered elsewhere already
            elif w.draining:
                task.orphaned_ms = now  # it answers what it holds; lost_grace_ms is the backstop
            else:
                w.in_flight.pop((tid, attempt))
                w.lost += 1
                self._lose(task, f"{wid} left the deployment (killed, or its link was lost)")
        self._touch(w)
        self._presence(now)

    def _presence(self, now: int) -> None:
        """Track since when no live worker speaks our protocol (the grace period counts from then)."""
        if any(w.alive and w.incompatible is None for w in self.workers.values()):
            self._no_workers_since = None
        elif self._no_workers_since is None:
            self._no_workers_since = now

    def _answered(self, w: WorkerState | None, tid: int, attempt: int) -> None:
        if w is not None and w.in_flight.pop((tid, attempt), None) is not None:
            self._touch(w)

    def _room(self, w: WorkerState) -> int:
        return w.concurrency * self.rules.per_slot - len(w.in_flight)

    def _quantum(self, w: WorkerState) -> int:
        """Free slots a busy worker needs before it is sent more: half of them, so that the evaluations
        it is sent travel together (one message) instead of one by one as each slot frees. It still never
        idles: the other half keeps its ``concurrency`` threads busy meanwhile."""
        return max(1, w.concurrency * self.rules.per_slot // 2)

    def _touch(self, w: WorkerState, *, quantum: bool = True) -> None:
        """Its load or usability changed: a fresh heap entry if it can take more."""
        w.version += 1
        room = self._room(w)
        if self.usable(w) and room > 0 and (not quantum or room >= self._quantum(w)):
            heapq.heappush(self._free, (len(w.in_flight) / w.concurrency, w.dispatched, w.wid, w.version))
            if len(self._free) > 4 * len(self.workers) + 64:  # too many stale entries: rebuild
                self._free = [e for e in self._free if self._fresh(e)]
                heapq.heapify(self._free)

    def _fresh(self, entry: tuple[float, int, str, int]) -> bool:
        w = self.workers.get(entry[2])
        return w is not None and w.version == entry[3]

    def _top(self) -> WorkerState | None:
        """The least-loaded free worker (dropping stale entries on the way)."""
        heap = self._free
        while heap:
            entry = heap[0]
            w = self.workers.get(entry[2])
            if w is not None and w.version == entry[3]:
                return w
            heapq.heappop(heap)
        return None

    def _unbatch(self, task: TaskState) -> None:
        if task.bid is not None:
            entry = self.batches.get(task.bid)
            if entry is not None:
                entry[1].discard(task.tid)
                if not entry[1]:
                    del self.batches[task.bid]
            task.bid = None

    def _result(self, ev: ResultArrived) -> None:
        w = self.workers.get(ev.wid)
        self._answered(w, ev.tid, ev.attempt)
        task = self.tasks.get(ev.tid)
        if task is None:
            self.counts["duplicates"] += 1
            return
        if ev.wid not in task.tried:  # it was never sent this task: not an answer (a stale or forged one)
            self.counts["errors"] += 1
            log.warning("ignoring a result for task %s from %s, which was never sent it", ev.tid, ev.wid)
            return
        result = ev.result
        result.worker = result.worker or ev.wid
        if w is not None:
            w.completed += 1
            w.busy_s += result.elapsed_s
        self.counts["completed"] += 1
        if not result.ok:
            self.counts["stream_failures"] += 1
        self._finish(task, result=result)  # the first result wins, whichever dispatch it answers

    def _refused(self, ev: Refused) -> None:
        w = self.workers.get(ev.wid)
        self._answered(w, ev.tid, ev.attempt)
        task = self.tasks.get(ev.tid)
        if task is None or ev.wid not in task.tried:
            return
        self.counts["errors"] += 1
        if w is not None:
            w.errors += 1
        if ev.attempt != task.attempt:
            return  # an old dispatch; the current one decides
        if ev.code == codec.DRAINING:
            if w is not None:
                w.draining = True
                self._touch(w)
            self._requeue(task)  # not a loss: the worker never started it
        elif ev.code == codec.STATE:
            self.counts["state_misses"] += 1
            task.state_misses += 1
            if w is not None:
                w.states.clear()  # its cache is not what we thought (it restarted): send states again
            if task.state_misses >= self.rules.max_state_misses:
                self._lose(task, f"{ev.wid} lost the world state {task.state_misses} times")
            else:
                self._requeue(task)
        elif ev.code in (codec.SCENE, codec.BACKEND):
            self._finish(task, error=EvaluationError(ev.reason))
        else:  # malformed / version / unknown type: this worker cannot speak to us; try another
            if w is not None and ev.code == codec.VERSION_MISMATCH:
                w.incompatible = ev.reason  # never send it more work
                self._touch(w)
            self._lose(task, f"{ev.wid} rejected the request ({ev.code}): {ev.reason}")

    def _batch_lost(self, bid: int, wid: str, reason: str) -> None:
        entry = self.batches.pop(bid, None)
        if entry is None:
            return
        w = self.workers.get(wid)
        if w is not None:
            w.states.clear()  # whatever states the batch carried did not arrive
        for tid in entry[1]:
            task = self.tasks.get(tid)
            if task is None or task.worker != wid or task.bid != bid:
                continue
            self._answered(w, tid, task.attempt)
            task.bid = None
            self._lose(task, reason)

    # -- decisions -------------------------------------------------------------------------------------
    def _dispatch(self, now: int) -> None:
        """Fill the free slots, least-loaded first, in one pass over the queue; one batch per worker."""
        if not self.pending:
            return
        assigned: dict[str, list[TaskState]] = {}
        waiting: list[TaskState] = []  # tasks whose able workers are all busy right now
        pending = self.pending
        while pending:
            w = self._top()
            if w is None:
                break
            task = pending.popleft()
            if task.cancelled:
                self._drop(task, queued=False)  # already popped
                continue
            if task.package is not None or task.tried:  # a package's or a lost task: look at them all
                chosen = self._choose(task)
                if chosen is None:
                    waiting.append(task)
                    continue
                w = chosen
            self._assign(task, w, now)
            if pending:  # in this round it may take all its room (with nothing left, the round is over)
                self._touch(w, quantum=False)
            mine = assigned.get(w.wid)
            if mine is None:
                assigned[w.wid] = [task]
            else:
                mine.append(task)
        pending.extendleft(reversed(waiting))
        for wid, tasks in assigned.items():
            w = self.workers[wid]
            self._touch(w)  # the next round: only once it has room for a quantum again
            self._batches(w, tasks)

    def _choose(self, task: TaskState) -> WorkerState | None:
        """The best free worker for a lost task or a package's task (None: none now). A lost task goes to a
        worker that has not had it, unless every live worker able to serve it has."""
        per_slot = self.rules.per_slot
        able = [w for w in self.workers.values() if self.usable(w) and self.serves(w, task.package)]
        untried = bool(task.tried) and any(w.wid not in task.tried for w in able)
        choice = [
            w
            for w in able
            if len(w.in_flight) < w.concurrency * per_slot and not (untried and w.wid in task.tried)
        ]
        return min(
            choice, key=lambda x: (len(x.in_flight) / x.concurrency, x.dispatched, x.wid), default=None
        )

    def _assign(self, task: TaskState, w: WorkerState, now: int) -> None:
        task.attempt += 1
        task.worker, task.sent_ms, task.orphaned_ms = w.wid, now, None
        task.tried.append(w.wid)
        w.in_flight[(task.tid, task.attempt)] = now
        w.dispatched += 1
        self.counts["dispatched"] += 1

    def _batches(self, w: WorkerState, tasks: list[TaskState]) -> None:
        """Cut the tasks for one worker into messages within the count and size limits, each with the
        states the worker does not hold yet (mirroring its LRU cache, in send order)."""
        r = self.rules
        items: list[tuple[int, int, bytes]] = []
        states: list[StateRef] = []
        size = 0
        for task in tasks:
            ref = task.state
            extra = len(task.payload) + (len(ref[1]) if ref is not None and ref[0] not in w.states else 0)
            if items and (len(items) >= r.max_batch or size + extra > r.max_batch_bytes):
                self._emit(w, items, states)
                items, states, size = [], [], 0
            if ref is not None:
                digest = ref[0]
                if digest in w.states:
                    w.states.move_to_end(digest)
                else:
                    if not any(d == digest for d, _ in states):
                        states.append(ref)
                    if w.state_capacity:
                        w.states[digest] = None
                        while len(w.states) > w.state_capacity:
                            w.states.popitem(last=False)
            items.append((task.tid, task.attempt, task.payload))
            size += extra
        self._emit(w, items, states)

    def _emit(self, w: WorkerState, items: list[tuple[int, int, bytes]], states: list[StateRef]) -> None:
        bid = self._next_bid
        self._next_bid += 1
        self.batches[bid] = (w.wid, {tid for tid, _, _ in items})
        for tid, _, _ in items:
            self.tasks[tid].bid = bid
        self.counts["batches"] += 1
        self.counts["states_sent"] += len(states)
        self._out.append(SendBatch(w.wid, bid, tuple(items), tuple(states)))

    def _hello(self, w: WorkerState, now: int) -> None:
        w.hello_sent_ms = now
        self._out.append(SendHello(w.wid))

    def _requeue(self, task: TaskState) -> None:
        """Back to the front of the queue without counting a loss (the worker never started it)."""
        self._unbatch(task)
        task.worker = None
        task.attempt += 1  # an answer to the old dispatch no longer counts as the current one
        self.pending.appendleft(task)

    def _lose(self, task: TaskState, reason: str) -> None:
        """Send a task again unless it has been lost too often."""
        self._unbatch(task)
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
        deadline_ms = r.request_timeout_ms * r.per_slot  # it may wait behind per_slot - 1 others per slot
        for w in list(self.workers.values()):
            before = len(w.in_flight)
            for (tid, attempt), sent in list(w.in_flight.items()):
                task = self.tasks.get(tid)
                if task is None or task.attempt != attempt or task.worker != w.wid:
                    if now - sent > deadline_ms:
                        del w.in_flight[(tid, attempt)]  # answered elsewhere; this one never will be
                    continue
                if task.orphaned_ms is not None and now - task.orphaned_ms >= r.lost_grace_ms:
                    del w.in_flight[(tid, attempt)]
                    w.lost += 1
                    self._lose(task, f"{w.wid} left the deployment while draining, without answering")
                elif now - sent > deadline_ms:
                    del w.in_flight[(tid, attempt)]
                    w.timeouts += 1
                    w.lost += 1
                    self.counts["timeouts"] += 1
                    self._lose(task, f"{w.wid} did not answer within {(now - sent) / 1000:.1f} s")
                    if w.alive and not w.suspect:  # hung or overloaded: nothing more until it answers
                        w.suspect = True
                        self._hello(w, now)
            if len(w.in_flight) != before:
                self._touch(w)
        for w in self.workers.values():  # greet new workers; refresh the others' load and memory now and then
            if (
                w.alive
                and w.incompatible is None
                and now - w.hello_sent_ms
                > (r.hello_retry_ms if w.info is None or w.suspect else r.refresh_ms)
            ):
                self._hello(w, now)
        for wid in [
            w.wid
            for w in self.workers.values()
            if not w.alive and w.left_ms is not None and now - w.left_ms > r.forget_ms and not w.in_flight
        ]:
            del self.workers[wid]
        if (
            self._no_workers_since is not None
            and self.tasks
            and now - self._no_workers_since >= r.no_worker_grace_ms
        ):
            reason = self._no_workers_reason()
            for task in list(self.tasks.values()):
                if task.worker is None:
                    self._finish(task, error=WorkersUnavailable(reason))
        self._fail_unserved(now)

    def _no_workers_reason(self) -> str:
        r = self.rules
        start = f"start `etamp worker --connect {r.connect_hint} --deployment {r.deployment}`"
        others = sorted((w.wid, w.incompatible) for w in self.workers.values() if w.alive and w.incompatible)
        if others:
            listed = "; ".join(f"{wid}: {why}" for wid, why in others[:3])
            return (
                f"no live worker of deployment {r.deployment!r} speaks this coordinator's wire protocol "
                f"{codec.VERSION} for {r.no_worker_grace_ms / 1000:g} s ({listed}): {codec.UPGRADE_HINT}, "
                f"or {start}"
            )
        return (
            f"no live workers in deployment {r.deployment!r} for {r.no_worker_grace_ms / 1000:g} s: {start}"
        )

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
        self._unbatch(task)
        job = self.jobs.get(task.job_id)
        if job is not None:
            job.outstanding.discard(task.tid)
        if queued and task.worker is None and not task.cancelled:  # only undispatched tasks sit in the queue
            with contextlib.suppress(ValueError):
                self.pending.remove(task)
