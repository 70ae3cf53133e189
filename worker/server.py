"""The stream-evaluation worker: a Zenoh session, a liveliness token, its own queryable, its own executor.

Zenoh runs query callbacks on its own threads; a slow handler there would stall the whole session, so the
callback only decodes the request and hands it to this worker's thread pool, which evaluates and replies.
Each executor thread keeps its own small LRU cache of worlds (a pybullet client must not be used by two
threads at once), keyed by (job, scene digest). On a miss the thread fetches the job's scene from the
coordinator's scene queryable, builds the world once via the family's backend, and reuses it; the state of
every request travels with it, so any worker can serve any request.

Shutdown (SIGTERM): drop the liveliness token first (the pool stops sending), answer late arrivals with a
``draining`` error (the pool re-sends them elsewhere), finish the evaluations already held, then close.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import zenoh

from domains.backends import BACKENDS, WorldBackend, get_backend
from services.bus import codec, keys
from services.bus.config import BusConfig

log = logging.getLogger("etamp.worker")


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
        self._executor = ThreadPoolExecutor(max_workers=concurrency, thread_name_prefix="etamp-eval")
        self._local = threading.local()
        self._lock = threading.Lock()
        self._draining = False
        self._busy = 0
        self._served = 0
        self._errors = 0
        self._worlds_built = 0
        self._all_worlds: list[OrderedDict[tuple[str, str], _World]] = []  # every thread's cache, for close
        self._session: zenoh.Session | None = None
        self._queryable: Any = None
        self._token: Any = None

    # -- lifecycle --------------------------------------------------------------------------------------
    def start(self) -> None:
        self._session = self.config.open()
        token_key = keys.worker_token(self.deployment, self.worker_id)
        # two workers with one id would share a queryable key: every request would run on both
        if any(r.ok is not None for r in self._session.liveliness().get(token_key, timeout=2.0)):
            self._session.close()
            self._session = None
            raise ValueError(
                f"worker id {self.worker_id!r} is already live in deployment {self.deployment!r}: "
                "give this worker another --id"
            )
        # queryable before token: when the pool sees the token, the queryable is already reachable
        # indirect=False: _on_query only decodes and hands off, so it runs on Zenoh's thread directly
        # (the default routes every query through one more Python thread)
        self._queryable = self._session.declare_queryable(
            keys.worker_eval(self.deployment, self.worker_id),
            zenoh.handlers.Callback(self._on_query, indirect=False),
        )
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
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        drained = threading.Thread(target=self._executor.shutdown, kwargs={"wait": True}, daemon=True)
        drained.start()
        drained.join(timeout_s)  # an evaluation still running after this is abandoned (the process exits)
        # keep answering "draining" a little longer: a request the pool sent just before it saw the token go
        # may still be on its way, and a vanished queryable would make it look lost
        time.sleep(self.linger_s)
        if self._queryable is not None:
            self._queryable.undeclare()
            self._queryable = None
        for cache in self._all_worlds if not drained.is_alive() else ():  # never under a running evaluation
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
                "v": codec.VERSION,
                "type": "hello",
                "worker": self.worker_id,
                "concurrency": self.concurrency,
                "pid": os.getpid(),
                "host": socket.gethostname(),
                "families": sorted(BACKENDS),
                "packages": self.packages,
                "busy": self._busy,
                "served": self._served,
                "errors": self._errors,
                "worlds": sum(len(c) for c in self._all_worlds),
                "worlds_built": self._worlds_built,
                "rss_mb": round(rss_mb(), 1),
                "draining": self._draining,
            }

    # -- Zenoh callback thread: decode and hand off ---------------------------------------------------
    def _on_query(self, query: zenoh.Query) -> None:
        data = query.payload.to_bytes() if query.payload is not None else b""
        try:
            msg = codec.decode_request(data)
        except codec.ProtocolError as exc:
            self._reply_error(query, exc.code, exc.reason, exc.task)
            return
        if isinstance(msg, codec.HelloRequest):
            query.reply(query.key_expr, codec.dumps(self.info()))
            query.drop()
            return
        with self._lock:
            if self._draining:
                draining = True
            else:
                draining = False
                self._busy += 1
        if draining:
            self._reply_error(query, codec.DRAINING, f"worker {self.worker_id} is shutting down", msg.task)
            return
        try:
            self._executor.submit(self._evaluate, query, msg)
        except RuntimeError:  # executor already shut down
            with self._lock:
                self._busy -= 1
            self._reply_error(query, codec.DRAINING, f"worker {self.worker_id} is shutting down", msg.task)

    def _reply_error(self, query: zenoh.Query, code: str, reason: str, task: str | None) -> None:
        with self._lock:
            self._errors += 1
        try:
            query.reply_err(codec.error_message(code, reason, task))
        finally:
            query.drop()

    # -- executor thread: evaluate and reply ----------------------------------------------------------
    def _evaluate(self, query: zenoh.Query, msg: codec.EvalMessage) -> None:
        try:
            try:
                world = self._world(msg.job, msg.digest)
            except codec.ProtocolError as exc:
                self._reply_error(query, exc.code, exc.reason, msg.task)
                return
            try:
                result = world.backend.evaluate(world.world, msg.to_request())
            except Exception as exc:  # a bug in a stream implementation: report it, keep serving
                log.exception("stream %s raised", msg.stream)
                self._reply_error(
                    query,
                    codec.BACKEND,
                    f"stream {msg.stream!r} raised on worker {self.worker_id}: {type(exc).__name__}: {exc}",
                    msg.task,
                )
                return
            result.worker = self.worker_id
            try:
                payload = codec.result_message(msg.task, result)
            except (TypeError, ValueError) as exc:
                self._reply_error(
                    query,
                    codec.BACKEND,
                    f"stream {msg.stream!r} returned a value that is not JSON: {exc}",
                    msg.task,
                )
                return
            with self._lock:  # count before replying, so a hello right after the reply sees it
                self._served += 1
            query.reply(query.key_expr, payload)
            query.drop()
        finally:
            with self._lock:
                self._busy -= 1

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
        if family == "package" and scene.get("package") not in self.packages:
            raise codec.ProtocolError(
                codec.SCENE,
                f"job {job}: worker {self.worker_id} does not serve domain package "
                f"{scene.get('package')!r} (start it with --package {scene.get('package')})",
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
                msg = codec.decode_reply(sample.payload.to_bytes())
            except codec.ProtocolError as exc:
                reasons.append(exc.reason)
                continue
            if not isinstance(msg, codec.SceneReply) or msg.digest != digest:
                reasons.append("scene reply does not match the request's digest")
                continue
            if codec.scene_digest(msg.scene) != digest:
                reasons.append("scene content does not match its digest")
                continue
            return msg.scene
        why = "; ".join(reasons) or f"no reply within {self.scene_timeout_s:g} s (is the job still running?)"
        raise codec.ProtocolError(codec.SCENE, f"job {job}: could not fetch its scene: {why}")


def _close_world(w: _World) -> None:
    try:
        w.backend.close_world(w.world)
    except Exception:
        log.exception("closing a world failed")
