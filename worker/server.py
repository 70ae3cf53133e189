"""The stream-evaluation worker: a Zenoh session, a liveliness token, an inbox, its own evaluation threads.

Pools publish batches of evaluations to the worker's inbox (``etamp/<dep>/workers/<id>/in``); one receiver
thread reads them from a FIFO channel, resolves each request's world state (sent along the first time,
named by digest afterwards: a small LRU cache the pool mirrors, updated here in the order batches arrive)
and queues the evaluations for ``concurrency`` threads (with concurrency 1 it evaluates them itself: one
thread hand-off less per evaluation). Each result goes to the pool's key as soon as it ends; results that
end while the previous message is being sent go together in the next one (nothing waits to be grouped).
Each thread keeps its own small LRU cache of worlds (a pybullet client must not be used by two threads at
once), keyed by (job, scene digest); on a miss it fetches the job's scene from the coordinator's scene
queryable, builds the world once via the family's backend and reuses it. The ``.../eval`` queryable answers
``hello`` (version, concurrency, packages, load); a coordinator of the old JSON protocol that queries it is
told, in JSON it can read, that versions differ.

Shutdown (SIGTERM): tell the pools it drains (they stop sending), answer late arrivals with a ``draining``
error (the pool re-sends them elsewhere), finish the evaluations already held, then drop the liveliness
token and close.
"""

from __future__ import annotations

import logging
import os
import queue
import socket
import threading
import time
from collections import OrderedDict
from typing import Any

import zenoh

from domains.backends import BACKENDS, WorldBackend, get_backend
from services.bus import codec, keys
from services.bus.config import BusConfig, open_session

log = logging.getLogger("etamp.worker")

STATE_CACHE = 512  # world states kept (the pool mirrors this many)
POOL_PUBLISHERS = 64  # pools this worker keeps a publisher for


def default_worker_id() -> str:
    host = "".join(c if c.isalnum() or c in "-_." else "-" for c in socket.gethostname())[:60] or "host"
    return f"{host}-{os.getpid()}"


def rss_mb() -> float:
    """Resident memory of this process in MiB (Linux), 0 where unknown."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


class _World:
    __slots__ = ("backend", "world")

    def __init__(self, backend: WorldBackend, world: Any) -> None:
        self.backend, self.world = backend, world


class _Work:
    __slots__ = ("item", "pool", "state")

    def __init__(self, item: codec.EvalItem, state: Any, pool: str) -> None:
        self.item, self.state, self.pool = item, state, pool


class WorkerServer:
    def __init__(
        self,
        config: BusConfig,
        deployment: str = "default",
        worker_id: str | None = None,
        concurrency: int = 1,
        max_worlds: int = 4,
        scene_timeout_s: float = 10.0,
        linger_s: float = 0.3,
        packages: list[str] | None = None,
        state_cache: int = STATE_CACHE,
    ) -> None:
        if concurrency < 1:
            raise ValueError(f"concurrency must be at least 1, got {concurrency}")
        if max_worlds < 1:
            raise ValueError(f"max_worlds must be at least 1, got {max_worlds}")
        self.config = config
        self.deployment = keys.check_name("deployment", deployment)
        self.worker_id = keys.check_name("worker id", worker_id or default_worker_id())
        self.concurrency = concurrency
        self.packages = sorted(packages or [])  # domain packages served besides the built-in families
        self.max_worlds = max_worlds
        self.scene_timeout_s = scene_timeout_s
        self.linger_s = linger_s
        self.state_cache = state_cache
        self._work: queue.SimpleQueue[_Work | None] = queue.SimpleQueue()
        self._threads: list[threading.Thread] = []
        self._receiver: threading.Thread | None = None
        self._local = threading.local()
        self._lock = threading.Lock()
        self._draining = False
        self._busy = 0
        self._served = 0
        self._errors = 0
        self._worlds_built = 0
        self._all_worlds: list[OrderedDict[tuple[str, str], _World]] = []  # every thread's cache, for close
        self._states: OrderedDict[str, Any] = OrderedDict()  # receiver thread only
        self._publishers: OrderedDict[str, Any] = OrderedDict()  # pool id -> publisher of its results
        self._pools: OrderedDict[str, None] = OrderedDict()  # the pools that sent it work, latest last
        self._out_lock = threading.Lock()
        self._outbox: dict[str, list[bytes]] = {}  # pool id -> entries not sent yet
        self._sending = False  # a thread is sending the outbox: others only add to it
        self._sent = threading.Condition(self._out_lock)  # notified when the outbox has been sent
        self._flushing = 0  # threads waiting on self._sent
        self._idle = threading.Condition(self._lock)  # notified when nothing is held any more
        self._legacy_told = False
        self._reply_prefix = codec.replies_prefix(self.worker_id)
        self._session: zenoh.Session | None = None
        self._queryable: Any = None
        self._inbox: Any = None
        self._token: Any = None

    # -- lifecycle --------------------------------------------------------------------------------------
    def start(self, session: zenoh.Session | None = None) -> None:
        """Serve on ``session`` (opened from the config if not given)."""
        self._session = session if session is not None else open_session(self.config)
        token_key = keys.worker_token(self.deployment, self.worker_id)
        # two workers with one id would share an inbox: every request would run on both
        if any(r.ok is not None for r in self._session.liveliness().get(token_key, timeout=2.0)):
            self._session.close()
            self._session = None
            raise ValueError(
                f"worker id {self.worker_id!r} is already live in deployment {self.deployment!r}: "
                "give this worker another --id"
            )
        # queryable and inbox before the token: when a pool sees the token, both are reachable.
        # indirect=False: _on_query only decodes and answers, so it runs on Zenoh's thread directly
        self._queryable = self._session.declare_queryable(
            keys.worker_eval(self.deployment, self.worker_id),
            zenoh.handlers.Callback(self._on_query, indirect=False),
        )
        self._inbox = self._session.declare_subscriber(
            keys.worker_in(self.deployment, self.worker_id), zenoh.handlers.FifoChannel(4096)
        )
        for i in range(self.concurrency if self.concurrency > 1 else 0):
            t = threading.Thread(target=self._evaluate_loop, name=f"etamp-eval-{i}", daemon=True)
            t.start()
            self._threads.append(t)
        self._receiver = threading.Thread(target=self._receive, name="etamp-inbox", daemon=True)
        self._receiver.start()
        self._token = self._session.liveliness().declare_token(token_key)
        log.info(
            "worker %s serving deployment %r (concurrency %d)",
            self.worker_id,
            self.deployment,
            self.concurrency,
        )

    def shutdown(self, timeout_s: float = 60.0) -> None:
        """Graceful stop: stop taking work, finish what is held (for at most ``timeout_s``),
        close the session."""
        with self._lock:
            self._draining = True
        deadline = time.monotonic() + timeout_s
        for pool in list(self._pools):  # the pools keep what it holds for it: it answers them
            self._send(pool, codec.DRAINING_ENTRY)
        self._flush(deadline)  # on the wire before anything else changes (another thread may hold the outbox)
        with self._idle:  # the held evaluations are finished first
            while self._busy and time.monotonic() < deadline:
                self._idle.wait(max(0.01, min(0.5, deadline - time.monotonic())))
            drained = not self._busy
        for _ in self._threads:
            self._work.put(None)
        for t in self._threads:
            t.join(max(0.0, deadline - time.monotonic()))
        # The token goes only now, after the notice and the answers: a pool hears of the token on another
        # thread than of its messages, and a token gone before the notice reads as a worker killed mid-batch
        # (its evaluations sent again elsewhere, run twice).
        self._flush(deadline)
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        # keep answering "draining" a little longer: a batch a pool sent just before it saw the token go
        # may still be on its way, and an inbox that vanished would make it look lost
        time.sleep(self.linger_s)
        for handle in (self._inbox, self._queryable):
            if handle is not None:
                handle.undeclare()
        self._inbox = self._queryable = None
        if self._receiver is not None:
            self._receiver.join(2.0)
        for cache in self._all_worlds if drained else ():  # never under a running evaluation
            for w in cache.values():
                _close_world(w)
            cache.clear()
        if self._session is not None:
            self._session.close()
            self._session = None
        log.info("worker %s stopped after %d evaluations", self.worker_id, self._served)

    def connected(self) -> bool:
        """Whether the session has a link to a router or a peer (the coordinator) right now."""
        session = self._session
        if session is None:
            return False
        try:
            return bool(list(session.info.routers_zid()) or list(session.info.peers_zid()))
        except Exception:  # the session is closing
            return False

    def info(self) -> dict[str, Any]:
        with self._lock:
            return {
                "worker": self.worker_id,
                "concurrency": self.concurrency,
                "pid": os.getpid(),
                "host": socket.gethostname(),
                "families": sorted(BACKENDS),
                "packages": self.packages,
                "states": self.state_cache,
                "busy": self._busy,
                "served": self._served,
                "errors": self._errors,
                "worlds": sum(len(c) for c in self._all_worlds),
                "worlds_built": self._worlds_built,
                "rss_mb": round(rss_mb(), 1),
                "draining": self._draining,
            }

    # -- control queries (Zenoh's thread) -------------------------------------------------------------
    def _on_query(self, query: zenoh.Query) -> None:
        data = query.payload.to_bytes() if query.payload is not None else b""
        try:
            try:
                codec.decode_control(data)
            except codec.ProtocolError as exc:
                if data[:1] == b"{":  # the old JSON protocol: answer in JSON it reads as a version mismatch
                    self._tell_legacy(exc.reason)
                    query.reply_err(codec.legacy_version_error(f"worker {self.worker_id}: {exc.reason}"))
                else:
                    query.reply_err(codec.error_reply(exc.code, f"worker {self.worker_id}: {exc.reason}"))
                return
            query.reply(query.key_expr, codec.hello_reply(self.info()))
        finally:
            query.drop()

    def _tell_legacy(self, reason: str) -> None:
        if not self._legacy_told:
            self._legacy_told = True
            log.error("a coordinator cannot use this worker: %s", reason)

    # -- the inbox (receiver thread) ------------------------------------------------------------------
    def _receive(self) -> None:
        inbox = self._inbox
        if inbox is None:
            return
        try:
            for sample in inbox:
                self._on_batch(sample.payload.to_bytes())
        except Exception:  # the subscriber was undeclared under us: we are stopping
            if self._inbox is not None:
                log.exception("the inbox of worker %s failed", self.worker_id)

    def _on_batch(self, data: bytes) -> None:
        try:
            batch = codec.decode_batch(data)
        except codec.ProtocolError as exc:
            with self._lock:
                self._errors += 1
            head = codec.peek_batch(data)
            if head is None:
                log.error("worker %s: unreadable message in its inbox: %s", self.worker_id, exc.reason)
                return
            self._send(head.pool, codec.batch_error(head.bid, exc.code, exc.reason))
            return
        pool = batch.pool
        self._pools[pool] = None
        self._pools.move_to_end(pool)
        while len(self._pools) > POOL_PUBLISHERS:
            self._pools.popitem(last=False)
        for bad in batch.bad:
            with self._lock:
                self._errors += 1
            self._send(pool, codec.item_error(bad.tid, bad.attempt, bad.code, bad.reason))
        with self._lock:
            draining = self._draining
        works: list[_Work] = []
        for item in batch.items:
            # the state cache first, for every item in order: the pool mirrors exactly these steps
            ref = item.state_ref
            if ref is None:
                state = None
            elif ref in batch.states:
                state = batch.states[ref]
                self._remember(ref, state)
            elif ref in self._states:
                state = self._states[ref]
                self._states.move_to_end(ref)
            else:
                self._refuse(pool, item, codec.STATE, f"worker {self.worker_id} does not hold state {ref}")
                continue
            if draining:
                self._refuse(pool, item, codec.DRAINING, f"worker {self.worker_id} is shutting down")
                continue
            works.append(_Work(item, state, pool))
        if not works:
            return
        with self._lock:  # once per batch
            self._busy += len(works)
        if self._threads:
            put = self._work.put
            for work in works:
                put(work)
        else:  # concurrency 1: this thread evaluates (the states are all resolved first)
            for work in works:
                self._run(work)

    def _remember(self, digest: str, state: Any) -> None:
        if not self.state_cache:
            return
        self._states[digest] = state
        self._states.move_to_end(digest)
        while len(self._states) > self.state_cache:
            self._states.popitem(last=False)

    def _send(self, pool: str, entry: bytes) -> None:
        """Queue ``entry`` for ``pool`` and send the outbox unless another thread is sending it: that thread
        takes this entry along with its next message (group commit: no waiting, fewer messages)."""
        with self._out_lock:
            queued = self._outbox.get(pool)
            if queued is None:
                self._outbox[pool] = [entry]
            else:
                queued.append(entry)
            if self._sending:
                return
            self._sending = True
        while True:
            with self._out_lock:
                box, self._outbox = self._outbox, {}
                if not box:
                    self._sending = False
                    if self._flushing:  # only _flush waits for it
                        self._sent.notify_all()
                    return
            for target, entries in box.items():
                try:
                    self._publisher(target).put(
                        codec.replies_message(self.worker_id, entries, self._reply_prefix)
                    )
                except Exception:  # the session is closing: the pool's timers re-send what it misses
                    log.warning("could not answer pool %s", target, exc_info=True)

    def _flush(self, deadline: float) -> None:
        """Wait until what was queued is sent, by whichever thread sends it (at most until ``deadline``)."""
        with self._sent:
            self._flushing += 1
            try:
                self._sent.wait_for(
                    lambda: not self._sending and not self._outbox, max(0.0, deadline - time.monotonic())
                )
            finally:
                self._flushing -= 1

    def _publisher(self, pool: str) -> Any:
        """Only the sending thread (``_send``) calls this, so the cache needs no lock of its own."""
        pub = self._publishers.get(pool)
        if pub is not None:
            if len(self._publishers) > 1:
                self._publishers.move_to_end(pool)
            return pub
        assert self._session is not None
        pub = self._session.declare_publisher(
            keys.pool_out(self.deployment, pool),
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=True,
        )
        self._publishers[pool] = pub
        while len(self._publishers) > POOL_PUBLISHERS:
            _, old = self._publishers.popitem(last=False)
            old.undeclare()
        return pub

    def _refuse(self, pool: str, item: codec.EvalItem, code: str, reason: str) -> None:
        with self._lock:
            self._errors += 1
        self._send(pool, codec.item_error(item.tid, item.attempt, code, reason))

    # -- evaluation threads ---------------------------------------------------------------------------
    def _evaluate_loop(self) -> None:
        while (work := self._work.get()) is not None:
            self._run(work)

    def _run(self, work: _Work) -> None:
        try:
            self._evaluate(work)
        except Exception:  # a reply that could not be published: the pool's timeout re-sends it
            log.exception("evaluation of %s failed to answer", work.item.stream)
        finally:
            with self._lock:  # the lock of self._idle
                self._busy -= 1
                if not self._busy and self._draining:  # only shutdown waits for it, once draining
                    self._idle.notify_all()

    def _evaluate(self, work: _Work) -> None:
        item, pool = work.item, work.pool
        try:
            world = self._world(item.job, item.digest)
        except codec.ProtocolError as exc:
            self._refuse(pool, item, exc.code, exc.reason)
            return
        try:
            result = world.backend.evaluate(world.world, item.to_request(work.state))
        except Exception as exc:  # a bug in a stream implementation: report it, keep serving
            log.exception("stream %s raised", item.stream)
            self._refuse(
                pool,
                item,
                codec.BACKEND,
                f"stream {item.stream!r} raised on worker {self.worker_id}: {type(exc).__name__}: {exc}",
            )
            return
        try:
            entry = codec.result_entry(item.tid, item.attempt, result)
        except ValueError as exc:
            self._refuse(
                pool,
                item,
                codec.BACKEND,
                f"stream {item.stream!r} returned outputs the bus cannot carry: {exc}",
            )
            return
        with self._lock:  # count before replying, so a hello right after the reply sees it
            self._served += 1
        self._send(pool, entry)

    def _cache(self) -> OrderedDict[tuple[str, str], _World]:
        cache = getattr(self._local, "worlds", None)
        if cache is None:
            cache = self._local.worlds = OrderedDict()
            with self._lock:
                self._all_worlds.append(cache)
        return cache

    def _world(self, job: str, digest: str) -> _World:
        cache = self._cache()
        key = (job, digest)
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
        scene = self._fetch_scene(job, digest)
        family = scene.get("family")
        package = scene.get("package")  # the domain package a package job's scene names
        if package is not None and package not in self.packages:
            raise codec.ProtocolError(
                codec.SCENE,
                f"job {job}: worker {self.worker_id} does not serve domain package "
                f"{package!r} (start it with --package {package})",
            )
        try:
            backend = get_backend(str(family))
        except KeyError as exc:
            raise codec.ProtocolError(codec.SCENE, f"job {job}: {exc.args[0]}") from None
        except Exception as exc:  # the backend module failed to import (missing dependency)
            raise codec.ProtocolError(
                codec.SCENE,
                f"job {job}: backend for family {family!r} unavailable on "
                f"worker {self.worker_id}: {type(exc).__name__}: {exc}",
            ) from None
        t0 = time.perf_counter()
        try:
            world = _World(backend, backend.build_world(scene))
        except Exception as exc:
            log.exception("building the world of job %s failed", job)
            raise codec.ProtocolError(
                codec.SCENE,
                f"job {job}: the scene could not be built on worker "
                f"{self.worker_id}: {type(exc).__name__}: {exc}",
            ) from None
        log.info("built world of job %s (%s) in %.3f s", job, family, time.perf_counter() - t0)
        cache[key] = world
        with self._lock:
            self._worlds_built += 1
        while len(cache) > self.max_worlds:
            _, old = cache.popitem(last=False)
            _close_world(old)
        return world

    def _fetch_scene(self, job: str, digest: str) -> dict[str, Any]:
        assert self._session is not None
        reasons: list[str] = []
        for reply in self._session.get(keys.job_scene(self.deployment, job), timeout=self.scene_timeout_s):
            sample = reply.ok
            if sample is None:  # an error reply: reply.result is its ReplyError
                reasons.append(reply.result.payload.to_bytes().decode(errors="replace"))
                continue
            try:
                _job, got, scene = codec.decode_scene(sample.payload.to_bytes())
            except codec.ProtocolError as exc:
                reasons.append(exc.reason)
                continue
            if got != digest:
                reasons.append("scene reply does not match the request's digest")
                continue
            if codec.scene_digest(scene) != digest:
                reasons.append("scene content does not match its digest")
                continue
            return scene
        why = "; ".join(reasons) or f"no reply within {self.scene_timeout_s:g} s (is the job still running?)"
        raise codec.ProtocolError(codec.SCENE, f"job {job}: could not fetch its scene: {why}")


def _close_world(w: _World) -> None:
    try:
        w.backend.close_world(w.world)
    except Exception:
        log.exception("closing a world failed")
