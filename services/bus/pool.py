"""The coordinator's worker pool: a StreamEvaluator that fans evaluations out to Zenoh workers.

The rules (least-loaded dispatch, re-dispatch on loss, draining, the grace periods, routing a domain
package's evaluations to the workers that serve it) are :class:`services.bus.dispatcher.Dispatcher`'s, which
does no I/O. This module is the thin Zenoh side of it:

- discovery and loss by liveliness (``etamp/<dep>/workers/*``, with history so workers already running
  are seen at once), each worker greeted with a ``hello`` query that tells its concurrency and packages;
- one query per dispatch to the worker's own key, its replies and its end turned into events;
- the futures the callers hold, settled as the dispatcher decides.

Zenoh callbacks only enqueue; one pool thread decodes, feeds the dispatcher and carries out its actions,
so there is no lock juggling between Zenoh's threads. Futures resolve on that thread outside its lock
(a done-callback may submit more); done-callbacks should be short.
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
from collections import deque
from collections.abc import Iterator
from concurrent.futures import Future, InvalidStateError
from dataclasses import dataclass
from typing import Any

import zenoh

from services.bus import codec, keys
from services.bus.config import BusConfig, BusSecurity, coordinator_config
from services.bus.dispatcher import (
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

TICK_MS = 50  # how often the dispatcher's timers run
HELLO_TIMEOUT_S = 5.0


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
class _RawReply:
    """A reply as Zenoh gave it: decoded on the pool thread, not on Zenoh's."""

    tid: str
    attempt: int
    wid: str
    ok: bool
    data: bytes


@dataclass(frozen=True)
class _RawHello:
    wid: str
    data: bytes


_CLOSE = object()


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
        no_worker_grace_s: float = 10.0,
        per_slot: int = 2,
        max_attempts: int = 3,
        lost_grace_s: float = 5.0,
        connect_hint: str | None = None,
        refresh_s: float = 5.0,
    ) -> None:
        if (session is None) == (config is None):
            raise ValueError("give exactly one of session= or config=")
        self.deployment = keys.check_name("deployment", deployment)
        self.request_timeout_s = request_timeout_s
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
        )
        self._owns_session = session is None
        if session is None:
            assert config is not None
            session = config.open()
        self._session: zenoh.Session = session
        self._nonce = secrets.token_hex(4)
        self._ids = itertools.count(1)
        self._events: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._lock = threading.Lock()  # guards the dispatcher's state against readers (stats, workers)
        self._changed = threading.Condition(self._lock)
        self._dispatcher = Dispatcher(self.rules, clock=monotonic_ms)
        self._wall_offset_s = time.time() - monotonic_ms() / 1000  # the dispatcher's clock -> wall clock
        self._futures: dict[str, Future[EvalResult]] = {}
        self._worker_keys: dict[str, str] = {}
        self._jobs: dict[str, _Job] = {}
        self._default_job: JobEvaluator | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name="etamp-pool", daemon=True)
        self._thread.start()
        # indirect=False: run the (enqueue-only) callbacks on Zenoh's thread; the default hands each one to a
        # fresh Python thread, which cost ~3.5 ms per evaluation here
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
            codec.dumps(
                {"v": codec.VERSION, "type": "scene", "job": job_id, "digest": digest, "scene": scene}
            ),
            package=str(scene["package"]) if scene.get("family") == "package" else None,
        )
        with self._lock:
            if self._closed:
                raise PoolClosed("the worker pool is closed")
            if job_id in self._jobs:
                raise ValueError(f"job {job_id!r} is already bound to this pool")
            self._jobs[job_id] = job
            self._events.put(JobOpened(job_id, job.package))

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
            keys.worker_eval(self.deployment, worker_id), payload=codec.HELLO, timeout=timeout_s
        ):
            if reply.ok is not None:
                return dict(codec.decode_reply(reply.ok.payload.to_bytes()).model_dump())
        raise PoolError(f"worker {worker_id!r} did not answer within {timeout_s:g} s")

    @property
    def session(self) -> zenoh.Session:
        return self._session

    def close(self) -> None:
        """Fail what is outstanding, stop the pool thread, undeclare everything and close an owned session."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._events.put(_CLOSE)
        self._thread.join(timeout=5.0)
        with contextlib.suppress(Exception):
            self._liveliness.undeclare()
        for job in list(self._jobs.values()):
            self._undeclare_job(job)
        if self._owns_session:
            with contextlib.suppress(Exception):
                self._session.close()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- called by JobEvaluator -------------------------------------------------------------------------
    def _submit(self, job: _Job, request: EvalRequest) -> Future[EvalResult]:
        fut: Future[EvalResult] = Future()
        tid = f"{self._nonce}-{next(self._ids)}"
        payload = codec.eval_message(tid, job.job_id, job.digest, request)
        with self._lock:
            if self._closed:
                fut.set_exception(PoolClosed("the worker pool is closed"))
                return fut
            self._futures[tid] = fut
            self._events.put(Submitted(tid, job.job_id, request.stream, payload))  # before any close: ordered
        fut.add_done_callback(lambda f: self._on_cancel(tid) if f.cancelled() else None)
        return fut

    def _on_cancel(self, tid: str) -> None:
        self._futures.pop(tid, None)
        self._events.put(Cancelled(tid))

    def _close_job(self, job: _Job) -> None:
        with self._lock:
            self._jobs.pop(job.job_id, None)
            self._events.put(JobClosed(job.job_id))
        self._undeclare_job(job)

    def _undeclare_job(self, job: _Job) -> None:
        if job.queryable is not None:
            with contextlib.suppress(Exception):
                job.queryable.undeclare()
            job.queryable = None

    # -- Zenoh callbacks: enqueue only ------------------------------------------------------------------
    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        wid = keys.worker_id_of(str(sample.key_expr))
        self._events.put(WorkerJoined(wid) if sample.kind == zenoh.SampleKind.PUT else WorkerLeft(wid))

    # -- the pool thread --------------------------------------------------------------------------------
    def _loop(self) -> None:
        next_tick = 0
        closing = False
        while not closing:
            batch = self._next_batch()
            settles: list[Settle] = []
            with self._changed:
                work: deque[Event] = deque()
                for item in batch:
                    if item is _CLOSE:
                        closing = True
                    elif (event := self._decode(item)) is not None:
                        work.append(event)
                now = monotonic_ms()
                if closing:
                    work.append(Shutdown())
                elif now >= next_tick:
                    work.append(Tick())
                    next_tick = now + TICK_MS
                while work:
                    event = work.popleft()
                    for action in self._handle(event):
                        if isinstance(action, Settle):
                            settles.append(action)
                        elif closing:  # nothing more goes out: Shutdown fails what is outstanding
                            continue
                        elif isinstance(action, SendEvaluation):
                            failed = self._send(action)
                            if failed is not None:
                                work.appendleft(failed)
                        else:
                            self._hello(action)
                self._changed.notify_all()
            # outside the lock: a done-callback may call back into the pool (submit, stats, capacity)
            for settle in settles:
                self._settle(settle)

    def _next_batch(self) -> list[Any]:
        try:
            batch = [self._events.get(timeout=TICK_MS / 1000)]
        except queue.Empty:
            return []
        with contextlib.suppress(queue.Empty):
            while True:
                batch.append(self._events.get_nowait())
        return batch

    def _handle(self, event: Event) -> list[Any]:
        try:
            return self._dispatcher.handle(event)
        except Exception:  # never let one bad event kill the pool thread, or every job hangs
            log.exception("pool event %s failed", type(event).__name__)
            return self._dispatcher.take_actions()

    def _decode(self, item: Event | _RawHello | _RawReply) -> Event | None:
        """Zenoh's bytes as the dispatcher's events (None: nothing to tell it)."""
        if isinstance(item, _RawHello):
            try:
                msg = codec.decode_reply(item.data)
            except codec.ProtocolError as exc:
                log.warning("worker %s answered hello badly: %s", item.wid, exc.reason)
                return None
            if not isinstance(msg, codec.HelloReply):
                return None
            return HelloAnswered(item.wid, msg.concurrency, tuple(msg.packages), msg.model_dump())
        if isinstance(item, _RawReply):
            try:
                msg = codec.decode_reply(item.data)
            except codec.ProtocolError as exc:
                if not item.ok:  # Zenoh's own error reply (e.g. b"Timeout"): the query's end decides
                    log.debug("zenoh error reply for %s from %s: %r", item.tid, item.wid, item.data[:80])
                    return None
                return Refused(
                    item.tid, item.attempt, item.wid, exc.code, f"bad reply from {item.wid}: {exc.reason}"
                )
            if isinstance(msg, codec.ResultReply):
                return ResultArrived(item.tid, item.attempt, item.wid, msg.to_result())
            if isinstance(msg, codec.ErrorReply):
                return Refused(item.tid, item.attempt, item.wid, msg.code, msg.reason)
            return Refused(
                item.tid,
                item.attempt,
                item.wid,
                codec.MALFORMED,
                f"unexpected {msg.type} reply from {item.wid}",
            )
        return item

    def _key(self, wid: str) -> str:
        key = self._worker_keys.get(wid)
        if key is None:
            key = self._worker_keys[wid] = keys.worker_eval(self.deployment, wid)
        return key

    def _send(self, action: SendEvaluation) -> SendFailed | None:
        tid, attempt, wid = action.tid, action.attempt, action.wid

        def on_reply(reply: zenoh.Reply) -> None:
            sample = reply.ok
            if sample is not None:
                self._events.put(_RawReply(tid, attempt, wid, True, sample.payload.to_bytes()))
            else:  # the worker's or Zenoh's error reply (reply.result is then its ReplyError)
                self._events.put(_RawReply(tid, attempt, wid, False, reply.result.payload.to_bytes()))

        def on_done() -> None:
            self._events.put(QueryEnded(tid, attempt, wid))

        try:
            self._session.get(
                self._key(wid),
                zenoh.handlers.Callback(on_reply, on_done, indirect=False),
                payload=action.payload,
                timeout=self.request_timeout_s,
                consolidation=zenoh.ConsolidationMode.NONE,
            )
        except Exception as exc:  # session closing: the dispatcher treats it as a lost dispatch
            return SendFailed(tid, attempt, wid, str(exc))
        return None

    def _hello(self, action: SendHello) -> None:
        wid = action.wid

        def on_reply(reply: zenoh.Reply) -> None:
            sample = reply.ok
            if sample is not None:
                self._events.put(_RawHello(wid, sample.payload.to_bytes()))

        try:
            self._session.get(
                self._key(wid),
                zenoh.handlers.Callback(on_reply, lambda: None, indirect=False),
                payload=codec.HELLO,
                timeout=HELLO_TIMEOUT_S,
            )
        except Exception as exc:
            log.warning("hello to %s failed: %s", wid, exc)

    def _settle(self, settle: Settle) -> None:
        fut = self._futures.pop(settle.tid, None)
        if fut is None:  # cancelled by the caller meanwhile
            return
        with contextlib.suppress(InvalidStateError):  # cancelled by the caller meanwhile
            if settle.error is not None:
                fut.set_exception(settle.error)
            else:
                assert settle.result is not None
                fut.set_result(settle.result)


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
