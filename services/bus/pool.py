"""The coordinator's worker pool: a StreamEvaluator that fans evaluations out to Zenoh workers.

The rules (least-loaded dispatch, batches, the world-state mirror, re-dispatch on loss, draining, the grace
periods, routing a domain package's evaluations to the workers that serve it) are
:class:`services.bus.dispatcher.Dispatcher`'s, which does no I/O. This module is the thin Zenoh side of it:

- discovery and loss by liveliness (``etamp/<dep>/workers/*``, with history so workers already running
  are seen at once), each worker greeted with a ``hello`` query that tells its protocol version,
  concurrency, packages and state cache;
- batches published to each worker's inbox, results read from this pool's own key as each evaluation ends
  (a publication costs a few microseconds where a query per evaluation cost about a hundred);
- the futures the callers hold, settled as the dispatcher decides.

Each event is handled where it arrives, under one lock, with no hand-off between threads (a hand-off costs
a wake-up and a GIL transfer per evaluation): a submission on the caller's thread (sent at once if a worker
has room), the results on the receiver thread, which reads them from a FIFO channel (a Python callback per
message costs ~12 us of GIL hand-off; the channel ~2) and feeds the dispatcher every message waiting at once;
liveliness, hello replies and the timers on a control thread, fed by enqueue-only Zenoh callbacks. Batches
go out under the lock, in the order decided (the state mirror relies on it); futures resolve outside it (a
done-callback may submit more); done-callbacks should be short.
Several jobs share one pool: ``bind_job(job_id, scene)`` returns that job's evaluator view.
``connected_pool`` is a pool on a client session of a router; the coordinator's ``embedded_pool``
(services.coordinator.local_workers) is one on a loopback peer with local worker processes.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import queue
import secrets
import threading
import time
from collections import OrderedDict
from collections.abc import Iterator
from concurrent.futures import Future, InvalidStateError
from dataclasses import dataclass
from threading import get_ident
from typing import Any

import zenoh

from services.bus import codec, keys
from services.bus.config import BusConfig, BusSecurity, coordinator_config, open_session
from services.bus.dispatcher import (
    DEFAULT_NO_WORKER_GRACE_S,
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
    PoolError,
    Refused,
    ResultArrived,
    Rules,
    SendBatch,
    SendFailed,
    SendHello,
    Settle,
    Shutdown,
    StateRef,
    Submitted,
    Tick,
    WorkerDraining,
    WorkerIncompatible,
    WorkerJoined,
    WorkerLeft,
    WorkersUnavailable,
)
from services.planner.evaluation import EvalRequest, EvalResult

log = logging.getLogger("etamp.bus.pool")

__all__ = [
    "EvaluationError",
    "EvaluationLost",
    "JobEvaluator",
    "PoolClosed",
    "PoolError",
    "WorkerPool",
    "WorkersUnavailable",
    "connected_pool",
]

TICK_MS = 100  # how often the dispatcher's timers run (their rules count in seconds)
DRAIN_MAX = 512  # results handled in one go by the receiver
HELLO_TIMEOUT_S = 5.0
INBOX_DEPTH = 1 << 16  # messages Zenoh may hold for the receiver thread before it waits
STATE_BLOBS = 2048  # packed world states kept, so a state is packed once, not per request
MAX_REQUEST_BYTES = codec.MAX_MESSAGE_BYTES // 2


def monotonic_ms() -> int:
    return time.monotonic_ns() // 1_000_000


def _ms(seconds: float) -> int:
    return round(seconds * 1000)


@dataclass(eq=False)
class _Job:
    job_id: str
    digest: str
    scene_reply: bytes
    package: str | None = None
    queryable: Any = None


@dataclass(frozen=True)
class _RawHello:
    """A hello reply as Zenoh gave it: decoded on the pool thread, not on Zenoh's."""

    wid: str
    data: bytes


_CLOSE = object()


class _PoolFuture(Future[EvalResult]):
    """A task's future: cancelling it tells the pool (in place of a done-callback on every future)."""

    _pool: WorkerPool | None = None
    _tid = 0

    def cancel(self) -> bool:
        if not super().cancel():
            return False
        if self._pool is not None:
            self._pool._on_cancel(self._tid)
        return True


class WorkerPool:
    """Evaluate streams on the workers of one deployment.

    ``WorkerPool(config=coordinator_config(...), deployment="default")`` opens (and owns) its session;
    pass ``session=`` to share an existing one. ``bind_job(job_id, scene)`` gives a job's StreamEvaluator.
    """

    def __init__(
        self,
        session: zenoh.Session | None = None,
        *,
        config: BusConfig | None = None,
        deployment: str = "default",
        request_timeout_s: float = 60.0,
        no_worker_grace_s: float = DEFAULT_NO_WORKER_GRACE_S,
        per_slot: int = 2,
        max_attempts: int = 3,
        lost_grace_s: float = 15.0,
        connect_hint: str | None = None,
        refresh_s: float = 5.0,
        forget_s: float = 10.0,
    ) -> None:
        if (session is None) == (config is None):
            raise ValueError("give exactly one of session= or config=")
        self.deployment = keys.check_name("deployment", deployment)
        if connect_hint is None and config is not None:
            eps = config.connect or config.listen
            connect_hint = eps[0].replace("0.0.0.0", "<this host>") if eps else None
        self.connect_hint = connect_hint or "tcp/<router>:7447"
        self.rules = Rules(
            deployment=self.deployment,
            connect_hint=self.connect_hint,
            request_timeout_ms=_ms(request_timeout_s),
            no_worker_grace_ms=_ms(no_worker_grace_s),
            per_slot=per_slot,
            max_attempts=max_attempts,
            lost_grace_ms=_ms(lost_grace_s),
            refresh_ms=_ms(refresh_s),
            forget_ms=_ms(forget_s),
        )
        self._owns_session = session is None
        if session is None:
            assert config is not None
            session = open_session(config, on_wait=lambda why: log.warning("worker pool: %s", why))
        self._session: zenoh.Session = session
        self.pool_id = secrets.token_hex(6)
        self._hello_payload = codec.hello_request(self.pool_id)
        self._batch_prefix = codec.batch_prefix(self.pool_id)
        self._ids = itertools.count(1)
        self._events: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._lock = threading.Lock()  # guards the dispatcher's state against readers (stats, workers)
        self._changed = threading.Condition(self._lock)
        self._dispatcher = Dispatcher(self.rules, clock=monotonic_ms)
        self._wall_offset_s = time.time() - monotonic_ms() / 1000  # the dispatcher's clock -> wall clock
        self._futures: dict[int, Future[EvalResult]] = {}
        self._publishers: dict[str, Any] = {}  # worker -> its inbox's publisher
        self._hello_keys: dict[str, str] = {}
        self._blobs: OrderedDict[str, bytes] = OrderedDict()
        self._blob_lock = threading.Lock()
        self._jobs: dict[str, _Job] = {}
        self._default_job: JobEvaluator | None = None
        self._closed = False
        self._shut = False  # the dispatcher has handled Shutdown: nothing more goes out
        self._waiting = 0  # threads in wait_for_workers (notified when the workers change)
        self._bad_replies = 0
        # submissions made by done-callbacks while the receiver thread settles futures: dispatched together
        # once the settling is over (one pass of the dispatcher, one batch per worker), not one by one
        self._rx_ident: int | None = None
        self._deferred: list[Event] | None = None
        # the results' inbox first: a worker may answer as soon as it gets a batch
        self._inbox = self._session.declare_subscriber(
            keys.pool_out(self.deployment, self.pool_id), zenoh.handlers.FifoChannel(INBOX_DEPTH)
        )
        self._receiver = threading.Thread(target=self._receive, name="etamp-pool-rx", daemon=True)
        self._receiver.start()
        self._thread = threading.Thread(target=self._control, name="etamp-pool", daemon=True)
        self._thread.start()
        # indirect=False: run the (enqueue-only) callbacks on Zenoh's thread; the default hands each one to a
        # fresh Python thread
        self._liveliness = self._session.liveliness().declare_subscriber(
            keys.workers_alive_pattern(self.deployment),
            zenoh.handlers.Callback(self._on_liveliness, indirect=False),
            history=True,
        )

    # -- public API -------------------------------------------------------------------------------------
    def bind_job(self, job_id: str, scene: dict[str, Any]) -> JobEvaluator:
        """Serve ``scene`` to workers under ``job_id`` and return the job's evaluator (close it when done)."""
        keys.check_name("job id", job_id)
        digest = codec.scene_digest(scene)
        job = _Job(
            job_id,
            digest,
            codec.scene_message(job_id, digest, scene),
            package=None if scene.get("package") is None else str(scene["package"]),  # a package job's
        )
        with self._lock:
            if self._closed:
                raise PoolClosed("the worker pool is closed")
            if job_id in self._jobs:
                raise ValueError(f"job {job_id!r} is already bound to this pool")
            self._jobs[job_id] = job
        self._run([JobOpened(job_id, job.package)])

        def serve_scene(query: zenoh.Query) -> None:
            query.reply(query.key_expr, job.scene_reply)
            query.drop()

        job.queryable = self._session.declare_queryable(keys.job_scene(self.deployment, job_id), serve_scene)
        view = JobEvaluator(self, job)
        if self._default_job is None:
            self._default_job = view
        return view

    def submit(self, request: EvalRequest) -> Future[EvalResult]:
        """StreamEvaluator of the first bound job (convenience for one-job pools)."""
        if self._default_job is None:
            raise PoolError("bind a job first: pool.bind_job(job_id, scene)")
        return self._default_job.submit(request)

    @property
    def capacity(self) -> int:
        return self.capacity_for(None)

    def capacity_for(self, package: str | None) -> int:
        """Evaluation slots of the workers that can serve a job (of ``package``,
        or of the built-in families)."""
        with self._lock:
            return self._dispatcher.capacity_for(package)

    def wait_for_workers(self, n: int = 1, timeout_s: float = 30.0) -> list[str]:
        """Block until ``n`` workers are live and have answered ``hello``; return their ids."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            self._waiting += 1
            try:
                while True:
                    ready = self._dispatcher.ready()
                    if len(ready) >= n:
                        return ready
                    left = deadline - time.monotonic()
                    if left <= 0 or self._closed:
                        raise WorkersUnavailable(
                            f"only {len(ready)} of {n} workers joined deployment {self.deployment!r} within "
                            f"{timeout_s:g} s: start `etamp worker --connect {self.connect_hint} "
                            f"--deployment {self.deployment}`"
                        )
                    self._changed.wait(min(left, 0.2))
            finally:
                self._waiting -= 1

    def workers(self) -> list[dict[str, Any]]:
        """One row per known worker (live ones first): for GET /workers and the dashboard."""
        wall = self._wall_offset_s
        with self._lock:
            rows = [
                {
                    "id": w.wid,
                    "alive": w.alive,
                    "draining": w.draining,
                    "suspect": w.suspect,
                    "incompatible": w.incompatible,
                    "concurrency": w.concurrency,
                    "in_flight": len(w.in_flight),
                    "dispatched": w.dispatched,
                    "completed": w.completed,
                    "redispatched_from": w.lost,
                    "timeouts": w.timeouts,
                    "errors": w.errors,
                    "busy_s": round(w.busy_s, 4),
                    "host": (w.info or {}).get("host"),
                    "pid": (w.info or {}).get("pid"),
                    "rss_mb": (w.info or {}).get("rss_mb"),
                    "worlds": (w.info or {}).get("worlds"),
                    "joined_at": wall + w.joined_ms / 1000,
                    "left_at": None if w.left_ms is None else wall + w.left_ms / 1000,
                }
                for w in self._dispatcher.workers.values()
            ]
        return sorted(rows, key=lambda r: (not r["alive"], r["id"]))

    def stats(self) -> dict[str, Any]:
        with self._lock:
            return {**self._dispatcher.stats(), "deployment": self.deployment}

    def probe(self, worker_id: str, timeout_s: float = 5.0) -> dict[str, Any]:
        """Ask one worker for its current ``hello`` (busy, cached worlds, RSS)."""
        for reply in self._session.get(
            keys.worker_eval(self.deployment, worker_id), payload=self._hello_payload, timeout=timeout_s
        ):
            if reply.ok is not None:
                return dict(codec.decode_hello_reply(reply.ok.payload.to_bytes()).info)
        raise PoolError(f"worker {worker_id!r} did not answer within {timeout_s:g} s")

    @property
    def session(self) -> zenoh.Session:
        return self._session

    def close(self) -> None:
        """Fail what is outstanding, stop the pool's threads, undeclare everything, close an owned session."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._events.put(_CLOSE)
        self._thread.join(timeout=5.0)
        if self._thread.is_alive():  # the control thread is stuck: shut the dispatcher down from here
            self._run([Shutdown()], closing=True)
        for handle in (self._liveliness, self._inbox, *self._publishers.values()):
            with contextlib.suppress(Exception):
                handle.undeclare()
        self._receiver.join(timeout=2.0)
        for job in list(self._jobs.values()):
            self._undeclare_job(job)
        for fut in list(self._futures.values()):  # submitted while it closed: never reached the thread
            with contextlib.suppress(InvalidStateError):
                fut.set_exception(PoolClosed("the worker pool was closed"))
        self._futures.clear()
        if self._owns_session:
            with contextlib.suppress(Exception):
                self._session.close()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- called by JobEvaluator -------------------------------------------------------------------------
    def _submit(self, job: _Job, request: EvalRequest) -> Future[EvalResult]:
        fut = _PoolFuture()
        if self._closed:
            fut.set_exception(PoolClosed("the worker pool is closed"))
            return fut
        tid = next(self._ids)
        try:
            state = self._state_ref(request)
            payload = codec.eval_item(
                tid, job.job_id, job.digest, request, None if state is None else state[0]
            )
        except (TypeError, ValueError, OverflowError) as exc:
            fut.set_exception(
                EvaluationError(f"stream {request.stream!r}: the request cannot be sent to a worker: {exc}")
            )
            return fut
        size = len(payload) + (0 if state is None else len(state[1]))
        if size > MAX_REQUEST_BYTES:
            fut.set_exception(
                EvaluationError(
                    f"stream {request.stream!r}: a request of {size} bytes exceeds the bus's "
                    f"{MAX_REQUEST_BYTES}-byte limit (inputs and world state)"
                )
            )
            return fut
        fut._pool, fut._tid = self, tid
        self._futures[tid] = fut
        event = Submitted(tid, job.job_id, request.stream, payload, state)
        deferred = self._deferred
        if deferred is not None and get_ident() == self._rx_ident:
            deferred.append(event)  # a done-callback on the receiver thread: sent with the others after it
        else:
            self._run([event])
        return fut

    def _state_ref(self, request: EvalRequest) -> StateRef | None:
        """(digest, packed state): packed once per state, named by its content."""
        if request.state is None:
            return None
        digest = request.state_digest
        if digest is not None:
            with self._blob_lock:
                blob = self._blobs.get(digest)
                if blob is not None:
                    self._blobs.move_to_end(digest)
                    return digest, blob
        blob = codec.pack(request.state)
        if digest is None:
            digest = codec.state_digest(blob)
        with self._blob_lock:
            self._blobs[digest] = blob
            while len(self._blobs) > STATE_BLOBS:
                self._blobs.popitem(last=False)
        return digest, blob

    def _on_cancel(self, tid: int) -> None:
        self._futures.pop(tid, None)
        self._run([Cancelled(tid)])

    def _close_job(self, job: _Job) -> None:
        with self._lock:
            self._jobs.pop(job.job_id, None)
        self._run([JobClosed(job.job_id)])
        self._undeclare_job(job)

    def _undeclare_job(self, job: _Job) -> None:
        if job.queryable is not None:
            with contextlib.suppress(Exception):
                job.queryable.undeclare()
            job.queryable = None

    # -- Zenoh's side: hand bytes over ------------------------------------------------------------------
    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        wid = keys.worker_id_of(str(sample.key_expr))
        self._events.put(WorkerJoined(wid) if sample.kind == zenoh.SampleKind.PUT else WorkerLeft(wid))

    def _receive(self) -> None:
        """The results' inbox: every message waiting, handled at once (ends when the subscriber goes).
        What the done-callbacks submit meanwhile is dispatched in one go after them."""
        inbox = self._inbox
        self._rx_ident = get_ident()
        replies = self._replies
        with contextlib.suppress(Exception):
            for sample in inbox:
                events = replies(sample.payload.to_bytes())
                while len(events) < DRAIN_MAX and (more := inbox.try_recv()) is not None:
                    events += replies(more.payload.to_bytes())
                if events:
                    self._received(events)

    def _received(self, events: list[Event]) -> None:
        """The receiver thread's events; what done-callbacks submit while it settles their futures is
        collected and dispatched in one go after them (until no callback submits more)."""
        while events:
            deferred: list[Event] = []
            self._deferred = deferred
            try:
                self._run(events)
            finally:
                self._deferred = None
            events = deferred

    # -- the control thread: liveliness, hellos, timers ---------------------------------------------------
    def _control(self) -> None:
        next_tick = 0
        closing = False
        while not closing:
            events: list[Event] = []
            for item in self._next_batch():
                if item is _CLOSE:
                    closing = True
                elif (event := self._decode(item)) is not None:
                    events.append(event)
            now = monotonic_ms()
            if closing:
                events.append(Shutdown())
            elif now >= next_tick:
                events.append(Tick())
                next_tick = now + TICK_MS
            if events:
                self._run(events, closing=closing)

    def _next_batch(self) -> list[Any]:
        try:
            batch = [self._events.get(timeout=TICK_MS / 1000)]
        except queue.Empty:
            return []
        with contextlib.suppress(queue.Empty):
            while True:
                batch.append(self._events.get_nowait())
        return batch

    def _run(self, events: list[Event], *, closing: bool = False) -> None:
        """Handle ``events`` and carry out what the dispatcher decides: batches and hellos go out under the
        lock, in order; futures are settled after it (a done-callback may call back into the pool)."""
        settles: list[Settle] = []
        with self._lock:  # the lock of self._changed (a Condition's own __enter__ is Python code)
            if self._shut:
                for event in events:  # after Shutdown nothing is dispatched: fail what still comes
                    if type(event) is Submitted:
                        settles.append(Settle(event.tid, error=PoolClosed("the worker pool is closed")))
            else:
                while events:
                    failed: list[Event] = []
                    for action in self._handle_all(events):
                        if type(action) is Settle:
                            settles.append(action)
                        elif closing:  # Shutdown fails what is outstanding; nothing more goes out
                            continue
                        elif type(action) is SendBatch:
                            if (lost := self._send(action)) is not None:
                                failed.append(lost)
                        elif type(action) is SendHello:
                            self._hello(action)
                    events = failed
                self._shut = closing
                if self._waiting:  # someone waits for workers (wait_for_workers)
                    self._changed.notify_all()
        settle = self._settle
        for action in settles:
            settle(action)

    def _handle_all(self, events: list[Event]) -> list[Action]:
        try:
            return self._dispatcher.handle_all(events)
        except Exception:  # never let one bad event kill the pool thread, or every job hangs
            log.exception("pool events failed: %s", ", ".join(sorted({type(e).__name__ for e in events})))
            return self._dispatcher.take_actions()

    def _replies(self, data: bytes) -> list[Event]:
        """A message from a worker as the dispatcher's events."""
        if not data:
            return []
        try:
            replies = codec.decode_replies(data)
        except codec.ProtocolError as exc:
            self._bad_replies += 1
            if self._bad_replies <= 10 or self._bad_replies % 1000 == 0:
                log.warning(
                    "unreadable message on pool %s (%d so far): %s",
                    self.pool_id,
                    self._bad_replies,
                    exc.reason,
                )
            return []
        events: list[Event] = []
        for msg in replies:
            if type(msg) is codec.ResultMsg:
                events.append(ResultArrived(msg.tid, msg.attempt, msg.wid, msg.result))
            elif type(msg) is codec.ItemError:
                events.append(Refused(msg.tid, msg.attempt, msg.wid, msg.code, msg.reason))
            elif type(msg) is codec.BatchError:
                events.append(BatchRefused(msg.bid, msg.wid, msg.code, msg.reason))
            elif type(msg) is codec.Draining:
                events.append(WorkerDraining(msg.wid))
        return events

    def _decode(self, item: Any) -> Event | None:
        """A control item as the dispatcher's event (None: nothing to tell it)."""
        if type(item) is _RawHello:
            try:
                hello = codec.decode_hello_reply(item.data)
            except codec.ProtocolError as exc:
                if exc.code == codec.VERSION_MISMATCH:
                    return WorkerIncompatible(item.wid, exc.reason)
                log.warning("worker %s answered hello badly: %s", item.wid, exc.reason)
                return None
            return HelloAnswered(item.wid, hello.concurrency, hello.packages, hello.info, hello.states)
        return item  # type: ignore[no-any-return]

    def _publisher(self, wid: str) -> Any:
        pub = self._publishers.get(wid)
        if pub is None:
            pub = self._publishers[wid] = self._session.declare_publisher(
                keys.worker_in(self.deployment, wid),
                congestion_control=zenoh.CongestionControl.BLOCK,
                express=True,
            )
            if len(self._publishers) > 2 * len(self._dispatcher.workers) + 16:
                self._prune_publishers()
        return pub

    def _prune_publishers(self) -> None:
        known = set(self._dispatcher.workers)
        for wid in [w for w in self._publishers if w not in known]:
            with contextlib.suppress(Exception):
                self._publishers.pop(wid).undeclare()

    def _send(self, action: SendBatch) -> SendFailed | None:
        try:
            data = codec.batch_message(self._batch_prefix, action.bid, action.items, action.states)
            self._publisher(action.wid).put(data)
        except Exception as exc:  # session closing: the dispatcher treats it as a lost batch
            return SendFailed(action.bid, action.wid, str(exc))
        return None

    def _hello(self, action: SendHello) -> None:
        wid = action.wid
        key = self._hello_keys.get(wid)
        if key is None:
            key = self._hello_keys[wid] = keys.worker_eval(self.deployment, wid)

        def on_reply(reply: zenoh.Reply) -> None:
            sample = reply.ok
            # an error reply (an old worker's JSON error, say) tells the version it speaks
            payload = sample.payload if sample is not None else reply.result.payload
            self._events.put(_RawHello(wid, payload.to_bytes()))

        try:
            self._session.get(
                key,
                zenoh.handlers.Callback(on_reply, lambda: None, indirect=False),
                payload=self._hello_payload,
                timeout=HELLO_TIMEOUT_S,
            )
        except Exception as exc:
            log.warning("hello to %s failed: %s", wid, exc)

    def _settle(self, settle: Settle) -> None:
        fut = self._futures.pop(settle.tid, None)
        if fut is None:  # cancelled by the caller meanwhile
            return
        try:
            if settle.error is not None:
                fut.set_exception(settle.error)
            else:
                assert settle.result is not None
                fut.set_result(settle.result)
        except InvalidStateError:  # cancelled by the caller meanwhile
            pass


class JobEvaluator:
    """One job's StreamEvaluator view of a shared pool: submit, capacity, close."""

    def __init__(self, pool: WorkerPool, job: _Job) -> None:
        self.pool, self._job = pool, job
        self.job_id, self.digest = job.job_id, job.digest
        self._closed = False

    def submit(self, request: EvalRequest) -> Future[EvalResult]:
        if self._closed:
            fut: Future[EvalResult] = Future()
            fut.set_exception(PoolClosed(f"job {self.job_id} is closed"))
            return fut
        return self.pool._submit(self._job, request)

    @property
    def capacity(self) -> int:
        return self.pool.capacity_for(self._job.package)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.pool._close_job(self._job)

    def __enter__(self) -> JobEvaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextlib.contextmanager
def connected_pool(
    connect: list[str],
    deployment: str = "default",
    *,
    wait_for: int = 0,
    wait_s: float = 30.0,
    security: BusSecurity | None = None,
    **pool_kwargs: Any,
) -> Iterator[WorkerPool]:
    """A pool that is a client of a router (``--connect tcp/router:7447``)
    and uses the workers found there."""
    config: BusConfig = coordinator_config(connect=connect, security=security)
    pool = WorkerPool(config=config, deployment=deployment, **pool_kwargs)
    try:
        if wait_for:
            pool.wait_for_workers(wait_for, timeout_s=wait_s)
        yield pool
    finally:
        pool.close()
