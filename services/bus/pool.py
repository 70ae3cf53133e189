"""The coordinator's worker pool: a StreamEvaluator that fans evaluations out to Zenoh workers.

- Discovery and loss by liveliness (``etamp/<dep>/workers/*``, with history so workers already running
  are seen at once); each new worker is greeted with a ``hello`` query that tells its concurrency.
- Least-loaded dispatch with at most ``per_slot`` evaluations in flight per worker concurrency slot (two
  in flight hide the round trip: measured 4 ms -> 0.3 ms of overhead per evaluation).
- An evaluation whose query ends without a reply (worker killed, link lost, timeout) or whose worker's
  token disappears is sent again, preferably to another worker; the first result wins and later ones are
  counted as duplicates, so nothing is lost or delivered twice. After ``max_attempts`` losses the future
  fails with :class:`EvaluationLost`.
- With no live worker for ``no_worker_grace_s`` the outstanding futures fail with
  :class:`WorkersUnavailable`, whose message says how to start one: a job never hangs on dead workers.

All state belongs to one dispatcher thread fed by an event queue (Zenoh callbacks only enqueue), so there
is no lock juggling between Zenoh's threads; futures resolve on that thread (outside its lock, so a done-callback may submit more), and
done-callbacks should be short.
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
from dataclasses import dataclass, field
from typing import Any

import zenoh

from services.bus import codec, keys
from services.bus.config import BusConfig, BusSecurity, coordinator_config
from services.planner.evaluation import EvalRequest, EvalResult, EvaluatorUnavailable

log = logging.getLogger("etamp.bus.pool")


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


@dataclass
class _Worker:
    wid: str
    key: str
    alive: bool = True
    draining: bool = False
    suspect: bool = False  # a query to it ended without a reply: no work until it answers a hello again
    concurrency: int = 1
    info: dict[str, Any] | None = None
    in_flight: dict[tuple[str, int], float] = field(default_factory=dict)  # (task, attempt) -> sent at
    dispatched: int = 0
    completed: int = 0
    lost: int = 0  # evaluations re-dispatched away from this worker
    timeouts: int = 0
    errors: int = 0
    busy_s: float = 0.0
    joined_at: float = field(default_factory=time.time)
    left_at: float | None = None
    hello_sent_at: float = 0.0


@dataclass(eq=False)
class _Job:
    job_id: str
    digest: str
    scene_reply: bytes
    queryable: Any = None
    outstanding: set[str] = field(default_factory=set)
    package: str | None = None  # a domain package's job: only workers that serve it get its evaluations


@dataclass(eq=False)
class _Task:
    tid: str
    job: _Job
    stream: str
    payload: bytes
    future: Future[EvalResult]
    attempt: int = 0  # id of the current dispatch
    losses: int = 0
    worker: str | None = None
    sent_at: float = 0.0
    orphaned_at: float | None = None  # its worker's token vanished at this time
    tried: list[str] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)
    created_at: float = field(default_factory=time.monotonic)


class WorkerPool:
    """Evaluate streams on the workers of one deployment.

    ``WorkerPool(config=coordinator_config(...), deployment="default")`` opens (and owns) its session;
    pass ``session=`` to share an existing one. ``bind_job(job_id, scene)`` gives a job's StreamEvaluator.
    """

    def __init__(self, session: zenoh.Session | None = None, *, config: BusConfig | None = None,
                 deployment: str = "default", request_timeout_s: float = 60.0, no_worker_grace_s: float = 10.0,
                 per_slot: int = 2, max_attempts: int = 3, lost_grace_s: float = 5.0,
                 connect_hint: str | None = None, refresh_s: float = 5.0) -> None:
        if (session is None) == (config is None):
            raise ValueError("give exactly one of session= or config=")
        self.deployment = keys.check_name("deployment", deployment)
        self.request_timeout_s = request_timeout_s
        self.no_worker_grace_s = no_worker_grace_s
        self.per_slot = max(1, per_slot)
        self.max_attempts = max(1, max_attempts)
        self.lost_grace_s = lost_grace_s
        self.refresh_s = refresh_s
        if connect_hint is None and config is not None:
            eps = config.connect or config.listen
            connect_hint = eps[0].replace("0.0.0.0", "<this host>") if eps else None
        self.connect_hint = connect_hint or "tcp/<router>:7447"
        self._owns_session = session is None
        self._session: zenoh.Session = session if session is not None else config.open()  # type: ignore[union-attr]
        self._nonce = secrets.token_hex(4)
        self._ids = itertools.count(1)
        self._events: queue.SimpleQueue[tuple[Any, ...]] = queue.SimpleQueue()
        self._lock = threading.Lock()  # guards the state below against readers (stats, workers)
        self._changed = threading.Condition(self._lock)
        self._workers: dict[str, _Worker] = {}
        self._tasks: dict[str, _Task] = {}
        self._pending: deque[_Task] = deque()
        self._jobs: dict[str, _Job] = {}
        self._default_job: JobEvaluator | None = None
        self._no_workers_since: float | None = time.monotonic()
        self._closed = False
        self._resolved: list[tuple[Future[EvalResult], EvalResult | None, BaseException | None]] = []
        self._stats = {"submitted": 0, "dispatched": 0, "completed": 0, "stream_failures": 0,
                       "redispatched": 0, "timeouts": 0, "duplicates": 0, "errors": 0, "failed": 0}
        self._thread = threading.Thread(target=self._loop, name="etamp-pool", daemon=True)
        self._thread.start()
        # indirect=False: run the (enqueue-only) callbacks on Zenoh's thread; the default hands each one to a
        # fresh Python thread, which cost ~3.5 ms per evaluation here
        self._liveliness = self._session.liveliness().declare_subscriber(
            keys.workers_alive_pattern(self.deployment),
            zenoh.handlers.Callback(self._on_liveliness, indirect=False), history=True)

    # -- public API -------------------------------------------------------------------------------------
    def bind_job(self, job_id: str, scene: dict[str, Any]) -> JobEvaluator:
        """Serve ``scene`` to workers under ``job_id`` and return the job's evaluator (close it when done)."""
        keys.check_name("job id", job_id)
        digest = codec.scene_digest(scene)
        job = _Job(job_id, digest, codec.dumps({"v": codec.VERSION, "type": "scene", "job": job_id,
                                                "digest": digest, "scene": scene}),
                   package=str(scene["package"]) if scene.get("family") == "package" else None)
        with self._lock:
            if self._closed:
                raise PoolClosed("the worker pool is closed")
            if job_id in self._jobs:
                raise ValueError(f"job {job_id!r} is already bound to this pool")
            self._jobs[job_id] = job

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
        """Evaluation slots of the workers that can serve a job (of ``package``, or of the built-in families)."""
        with self._lock:
            return max(1, sum(w.concurrency * self.per_slot for w in self._workers.values()
                              if self._usable(w) and self._serves(w, package)))

    def wait_for_workers(self, n: int = 1, timeout_s: float = 30.0) -> list[str]:
        """Block until ``n`` workers are live and have answered ``hello``; return their ids."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                ready = [w.wid for w in self._workers.values() if self._usable(w) and w.info is not None]
                if len(ready) >= n:
                    return sorted(ready)
                left = deadline - time.monotonic()
                if left <= 0 or self._closed:
                    raise WorkersUnavailable(
                        f"only {len(ready)} of {n} workers joined deployment {self.deployment!r} within "
                        f"{timeout_s:g} s: start `etamp worker --connect {self.connect_hint} "
                        f"--deployment {self.deployment}`")
                self._changed.wait(min(left, 0.2))

    def workers(self) -> list[dict[str, Any]]:
        """One row per known worker (live ones first): for GET /workers and the dashboard."""
        with self._lock:
            rows = [{"id": w.wid, "alive": w.alive, "draining": w.draining, "suspect": w.suspect,
                     "concurrency": w.concurrency,
                     "in_flight": len(w.in_flight), "dispatched": w.dispatched, "completed": w.completed,
                     "redispatched_from": w.lost, "timeouts": w.timeouts, "errors": w.errors,
                     "busy_s": round(w.busy_s, 4), "host": (w.info or {}).get("host"),
                     "pid": (w.info or {}).get("pid"), "rss_mb": (w.info or {}).get("rss_mb"),
                     "worlds": (w.info or {}).get("worlds"), "joined_at": w.joined_at, "left_at": w.left_at}
                    for w in self._workers.values()]
        return sorted(rows, key=lambda r: (not r["alive"], r["id"]))

    def stats(self) -> dict[str, Any]:
        with self._lock:
            alive = [w for w in self._workers.values() if w.alive]
            return {**self._stats, "deployment": self.deployment, "pending": len(self._pending),
                    "outstanding": len(self._tasks),
                    "in_flight": sum(len(w.in_flight) for w in self._workers.values()),
                    "workers_alive": len(alive), "workers_known": len(self._workers),
                    "slots": sum(w.concurrency for w in alive), "jobs": len(self._jobs),
                    "per_worker_completed": {w.wid: w.completed for w in self._workers.values()}}

    def probe(self, worker_id: str, timeout_s: float = 5.0) -> dict[str, Any]:
        """Ask one worker for its current ``hello`` (busy, cached worlds, RSS)."""
        for reply in self._session.get(keys.worker_eval(self.deployment, worker_id), payload=codec.HELLO,
                                       timeout=timeout_s):
            if reply.ok is not None:
                return dict(codec.decode_reply(reply.ok.payload.to_bytes()).model_dump())
        raise PoolError(f"worker {worker_id!r} did not answer within {timeout_s:g} s")

    @property
    def session(self) -> zenoh.Session:
        return self._session

    def close(self) -> None:
        """Fail what is outstanding, stop the dispatcher, undeclare everything and close an owned session."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._events.put(("close",))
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
        self._events.put(("submit", _Task(tid, job, request.stream, payload, fut)))
        return fut

    def _close_job(self, job: _Job) -> None:
        self._events.put(("close_job", job))
        self._undeclare_job(job)

    def _undeclare_job(self, job: _Job) -> None:
        if job.queryable is not None:
            with contextlib.suppress(Exception):
                job.queryable.undeclare()
            job.queryable = None

    # -- Zenoh callbacks: enqueue only ------------------------------------------------------------------
    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        self._events.put(("alive", keys.worker_id_of(str(sample.key_expr)), sample.kind == zenoh.SampleKind.PUT))

    # -- dispatcher thread ------------------------------------------------------------------------------
    def _loop(self) -> None:
        last_timers = 0.0
        stop = False
        while not stop:
            try:
                ev = self._events.get(timeout=0.05)
            except queue.Empty:
                ev = None
            with self._changed:
                while ev is not None:
                    if ev[0] == "close":
                        stop = True
                    else:
                        try:
                            self._handle(ev)
                        except Exception:  # never let one bad event kill the dispatcher
                            log.exception("pool event %s failed", ev[0])
                    try:
                        ev = self._events.get_nowait()
                    except queue.Empty:
                        ev = None
                if stop:
                    self._fail_all(PoolClosed("the worker pool was closed"))
                else:
                    try:
                        now = time.monotonic()
                        if now - last_timers >= 0.05:
                            self._timers(now)
                            last_timers = now
                        self._dispatch()
                    except Exception:  # the dispatcher must outlive any one bad task, or every job hangs
                        log.exception("pool dispatch failed; continuing")
                self._changed.notify_all()
                resolved, self._resolved = self._resolved, []
            # outside the lock: a done-callback may call back into the pool (submit, stats, capacity)
            for fut, result, exc in resolved:
                with contextlib.suppress(InvalidStateError):  # cancelled by the caller meanwhile
                    if exc is not None:
                        fut.set_exception(exc)
                    else:
                        fut.set_result(result)  # type: ignore[arg-type]

    def _handle(self, ev: tuple[Any, ...]) -> None:
        kind = ev[0]
        if kind == "submit":
            task: _Task = ev[1]
            if task.job.job_id not in self._jobs:
                self._resolved.append((task.future, None, PoolClosed(f"job {task.job.job_id} is closed")))
                return
            self._stats["submitted"] += 1
            self._tasks[task.tid] = task
            task.job.outstanding.add(task.tid)
            self._pending.append(task)
        elif kind == "reply":
            self._on_reply(*ev[1:])
        elif kind == "done":
            self._on_done(*ev[1:])
        elif kind == "alive":
            self._on_alive(ev[1], ev[2])
        elif kind == "hello":
            w = self._workers.get(ev[1])
            if w is not None:
                try:
                    msg = codec.decode_reply(ev[2])
                except codec.ProtocolError as exc:
                    log.warning("worker %s answered hello badly: %s", ev[1], exc.reason)
                    return
                if isinstance(msg, codec.HelloReply):
                    w.info = msg.model_dump()
                    w.concurrency = msg.concurrency
                    w.suspect = False
        elif kind == "close_job":
            job: _Job = ev[1]
            self._jobs.pop(job.job_id, None)
            for tid in list(job.outstanding):
                task = self._tasks.get(tid)
                if task is not None:
                    self._finish(task, exc=PoolClosed(f"job {job.job_id} was closed"))

    def _on_alive(self, wid: str, alive: bool) -> None:
        w = self._workers.get(wid)
        if alive:
            if w is None or not w.alive:
                w = self._workers[wid] = _Worker(wid, keys.worker_eval(self.deployment, wid))
                log.info("worker %s joined deployment %s", wid, self.deployment)
                self._hello(w)
            self._no_workers_since = None
            return
        if w is None or not w.alive:
            return
        w.alive, w.left_at = False, time.time()
        log.info("worker %s left deployment %s with %d in flight", wid, self.deployment, len(w.in_flight))
        now = time.monotonic()
        for tid, attempt in list(w.in_flight):
            task = self._tasks.get(tid)
            if task is not None and task.attempt == attempt and task.worker == wid:
                # Its query ends by itself when the worker is gone (SIGKILL: ms; lease expiry: ~2 s) and the task
                # is re-sent then; a draining worker still answers. lost_grace_s is only the backstop.
                task.orphaned_at = now
        if not any(x.alive for x in self._workers.values()):
            self._no_workers_since = now

    def _hello(self, w: _Worker) -> None:
        w.hello_sent_at = time.monotonic()
        wid = w.wid

        def on_reply(reply: zenoh.Reply) -> None:
            if reply.ok is not None:
                self._events.put(("hello", wid, reply.ok.payload.to_bytes()))

        try:
            self._session.get(w.key, zenoh.handlers.Callback(on_reply, lambda: None, indirect=False), payload=codec.HELLO,
                              timeout=5.0)
        except Exception as exc:
            log.warning("hello to %s failed: %s", wid, exc)

    def _usable(self, w: _Worker) -> bool:
        return w.alive and not w.draining and not w.suspect

    @staticmethod
    def _serves(w: _Worker, package: str | None) -> bool:
        return package is None or package in ((w.info or {}).get("packages") or ())

    def _dispatch(self) -> None:
        if not self._pending:
            return
        usable = [w for w in self._workers.values() if self._usable(w)]
        waiting: list[_Task] = []  # re-sent tasks whose untried workers are all busy right now
        while self._pending:
            free = [w for w in usable if len(w.in_flight) < w.concurrency * self.per_slot]
            if not free:
                break
            task = self._pending.popleft()
            if task.future.cancelled():
                self._drop(task, queued=False)  # already popped: no O(n) search of the queue
                continue
            able = [w for w in usable if self._serves(w, task.job.package)]
            fits = [w for w in free if self._serves(w, task.job.package)]
            # a lost task goes to a worker that has not had it, unless every live worker has
            if task.tried and any(w.wid not in task.tried for w in able):
                choice = [w for w in fits if w.wid not in task.tried]
            else:
                choice = fits
            if not choice:
                waiting.append(task)
                continue
            self._send(task, min(choice, key=lambda x: (len(x.in_flight) / x.concurrency, x.dispatched)))
        self._pending.extendleft(reversed(waiting))

    def _send(self, task: _Task, w: _Worker) -> None:
        task.attempt += 1
        attempt, tid, wid = task.attempt, task.tid, w.wid
        task.worker, task.sent_at, task.orphaned_at = wid, time.monotonic(), None
        task.tried.append(wid)
        w.in_flight[(tid, attempt)] = task.sent_at
        w.dispatched += 1
        self._stats["dispatched"] += 1

        def on_reply(reply: zenoh.Reply) -> None:
            if reply.ok is not None:
                self._events.put(("reply", tid, attempt, wid, True, reply.ok.payload.to_bytes()))
            else:
                self._events.put(("reply", tid, attempt, wid, False, reply.err.payload.to_bytes()))

        def on_done() -> None:
            self._events.put(("done", tid, attempt, wid))

        try:
            self._session.get(w.key, zenoh.handlers.Callback(on_reply, on_done, indirect=False), payload=task.payload,
                              timeout=self.request_timeout_s, consolidation=zenoh.ConsolidationMode.NONE)
        except Exception as exc:  # session closing: treat as a lost dispatch
            w.in_flight.pop((tid, attempt), None)
            self._lose(task, f"could not send to {wid}: {exc}")

    def _on_reply(self, tid: str, attempt: int, wid: str, ok: bool, data: bytes) -> None:
        w = self._workers.get(wid)
        task = self._tasks.get(tid)
        if task is None:
            if ok:
                self._stats["duplicates"] += 1
            return
        try:
            msg = codec.decode_reply(data)
        except codec.ProtocolError as exc:
            if not ok:  # Zenoh's own error reply (e.g. b"Timeout"): the query's end decides, in _on_done
                log.debug("zenoh error reply for %s from %s: %r", tid, wid, data[:80])
                return
            msg = codec.ErrorReply(code=exc.code, reason=f"bad reply from {wid}: {exc.reason}")
        if isinstance(msg, codec.ResultReply):
            result = msg.to_result()
            result.worker = result.worker or wid
            if w is not None:
                w.completed += 1
                w.busy_s += result.elapsed_s
                w.in_flight.pop((tid, attempt), None)
            self._stats["completed"] += 1
            if not result.ok:
                self._stats["stream_failures"] += 1
            self._finish(task, result=result)
            return
        if not isinstance(msg, codec.ErrorReply):
            msg = codec.ErrorReply(code=codec.MALFORMED, reason=f"unexpected {msg.type} reply from {wid}")
        self._stats["errors"] += 1
        if w is not None:
            w.errors += 1
            w.in_flight.pop((tid, attempt), None)
        if attempt != task.attempt:
            return  # an old dispatch; the current one decides
        if msg.code == codec.DRAINING:
            if w is not None:
                w.draining = True
            task.worker = None
            task.attempt += 1  # the old query's on_done no longer counts
            self._pending.appendleft(task)  # not a loss: the worker never started it
        elif msg.code in (codec.SCENE, codec.BACKEND):
            self._finish(task, exc=EvaluationError(msg.reason))
        else:  # malformed / version / unknown type: this worker cannot speak to us; try another
            if w is not None and msg.code == codec.VERSION_MISMATCH:
                w.draining = True  # never send it more work
            self._lose(task, f"{wid} rejected the request ({msg.code}): {msg.reason}")

    def _on_done(self, tid: str, attempt: int, wid: str) -> None:
        w = self._workers.get(wid)
        sent = w.in_flight.pop((tid, attempt), None) if w is not None else None
        task = self._tasks.get(tid)
        if task is None or task.attempt != attempt or task.worker != wid:
            return
        # the query ended without a result: the worker died, the link broke, or it timed out
        elapsed = time.monotonic() - (sent or task.sent_at)
        if w is not None and w.alive and elapsed >= self.request_timeout_s * 0.95:
            w.timeouts += 1
            self._stats["timeouts"] += 1
            reason = f"{wid} timed out after {elapsed:.1f} s"
        elif w is not None and not w.alive:
            reason = f"{wid} died"
        else:
            reason = f"{wid} ended the query without a reply (crashed, exited or lost its link)"
            if w is not None:  # probably dying (its token goes next): send it nothing until it answers
                w.suspect = True
                self._hello(w)
        if w is not None:
            w.lost += 1
        self._lose(task, reason)

    def _lose(self, task: _Task, reason: str) -> None:
        """Send a task again unless it has been lost too often."""
        task.reasons.append(reason)
        task.losses += 1
        task.worker = None
        task.attempt += 1
        if task.losses >= self.max_attempts:
            self._finish(task, exc=EvaluationLost(
                f"evaluation of stream {task.stream!r} was lost {task.losses} times: {'; '.join(task.reasons)}"))
            return
        self._stats["redispatched"] += 1
        log.info("re-dispatching %s (%s)", task.tid, reason)
        self._pending.appendleft(task)

    def _timers(self, now: float) -> None:
        for task in list(self._tasks.values()):
            if task.worker is None:
                continue
            if task.orphaned_at is not None and now - task.orphaned_at >= self.lost_grace_s:
                w = self._workers.get(task.worker)
                if w is not None:
                    w.lost += 1
                self._lose(task, f"{task.worker} left the deployment")
            elif now - task.sent_at > self.request_timeout_s + 2.0:  # Zenoh's own timeout never fired
                self._lose(task, f"{task.worker} timed out after {now - task.sent_at:.1f} s")
        for w in self._workers.values():  # greet new workers; refresh the others' load and memory now and then
            if w.alive and now - w.hello_sent_at > (1.0 if w.info is None or w.suspect else self.refresh_s):
                self._hello(w)
        # forget workers that left long ago
        for wid in [w.wid for w in self._workers.values() if not w.alive and w.left_at and time.time() - w.left_at > 300]:
            del self._workers[wid]
        if self._no_workers_since is not None and self._tasks and now - self._no_workers_since >= self.no_worker_grace_s:
            reason = (f"no live workers in deployment {self.deployment!r} for {self.no_worker_grace_s:g} s: start "
                      f"`etamp worker --connect {self.connect_hint} --deployment {self.deployment}`")
            for task in list(self._tasks.values()):
                if task.worker is None:
                    self._finish(task, exc=WorkersUnavailable(reason))
        self._fail_unserved(now)

    def _fail_unserved(self, now: float) -> None:
        """A domain package's evaluations that no live worker serves fail after the grace period, saying so."""
        unserved: dict[str, bool] = {}
        for task in list(self._tasks.values()):
            package = task.job.package
            if package is None or task.worker is not None or now - task.created_at < self.no_worker_grace_s:
                continue
            if package not in unserved:
                unserved[package] = not any(self._usable(w) and self._serves(w, package)
                                            for w in self._workers.values())
            if unserved[package]:
                self._finish(task, exc=WorkersUnavailable(
                    f"no live worker of deployment {self.deployment!r} serves domain package {package!r}: start "
                    f"`etamp worker --connect {self.connect_hint} --deployment {self.deployment} --package {package}`"))

    def _finish(self, task: _Task, result: EvalResult | None = None, exc: BaseException | None = None) -> None:
        """Settle a task; its future resolves once the dispatcher lets go of the lock."""
        self._drop(task)
        if exc is not None:
            self._stats["failed"] += 1
        self._resolved.append((task.future, result, exc))

    def _drop(self, task: _Task, *, queued: bool = True) -> None:
        self._tasks.pop(task.tid, None)
        task.job.outstanding.discard(task.tid)
        if queued and task.worker is None:  # only undispatched tasks can sit in the queue
            with contextlib.suppress(ValueError):
                self._pending.remove(task)

    def _fail_all(self, exc: BaseException) -> None:
        for task in list(self._tasks.values()):
            self._finish(task, exc=exc)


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
def connected_pool(connect: list[str], deployment: str = "default", *, wait_for: int = 0,
                   wait_s: float = 30.0, security: BusSecurity | None = None,
                   **pool_kwargs: Any) -> Iterator[WorkerPool]:
    """A pool that is a client of a router (``--connect tcp/router:7447``) and uses the workers found there."""
    config: BusConfig = coordinator_config(connect=connect, security=security)
    pool = WorkerPool(config=config, deployment=deployment, **pool_kwargs)
    try:
        if wait_for:
            pool.wait_for_workers(wait_for, timeout_s=wait_s)
        yield pool
    finally:
        pool.close()
