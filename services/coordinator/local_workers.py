"""The embedded default: N local worker processes (``etamp worker``) next to the coordinator.

``LocalWorkers`` spawns ``etamp worker --connect <endpoint> ...`` subprocesses, waits until
the pool sees them live (when given a pool), and stops them with SIGTERM (graceful), then SIGKILL.
Each worker is told this process's pid (``--parent-pid``) and exits by itself when this process is gone,
even after a ``kill -9``. With ``respawn=True`` a supervisor thread reaps workers that exit and starts
them again under the same id, at once the first time and with a growing backoff while they keep dying.
``embedded_pool`` is the one-call form used by ``etamp serve`` / ``etamp plan --workers N``: a loopback
peer session, a pool on it and N local workers (``services.bus.pool.connected_pool`` joins a router instead).
Starting worker processes is the coordinator's job, not the bus's: the bus only talks to workers.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from services.bus.config import BusSecurity, coordinator_config, listen_endpoint
from services.bus.pool import WorkerPool, WorkersUnavailable

log = logging.getLogger("etamp.coordinator.local_workers")

REPO = Path(__file__).resolve().parents[2]  # the source tree the workers run from
# `python -m services.cli` would run the CLI as __main__, whose CliError is not the one subcommands raise
# (their errors would show as tracebacks); importing the module keeps one CliError.
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]
SUPERVISE_S = 0.2  # how often the supervisor looks for exited workers
BACKOFF_FIRST_S = 0.5  # delay before the 2nd restart in a row; doubles per further quick death
BACKOFF_MAX_S = 30.0
STABLE_S = 30.0  # a worker that ran this long before dying is restarted at once (its backoff is reset)


@dataclass
class _Slot:
    """One local worker id and its current process; ``deaths`` counts quick deaths in a row."""

    wid: str
    proc: subprocess.Popen[bytes]
    started: float
    deaths: int = 0
    restarts: int = 0
    restart_at: float | None = None  # when the next start is due (set while it waits out its backoff)


class LocalWorkers:
    """``with LocalWorkers(4, "tcp/127.0.0.1:7447", "default", pool=pool): ...``"""

    def __init__(
        self,
        n: int,
        endpoint: str,
        deployment: str = "default",
        *,
        pool: WorkerPool | None = None,
        concurrency: int = 1,
        mode: str = "peer",
        start_timeout_s: float = 60.0,
        id_prefix: str | None = None,
        log_dir: Path | None = None,
        extra_args: list[str] | None = None,
        respawn: bool = False,
        env: dict[str, str] | None = None,
    ) -> None:
        if n < 0:
            raise ValueError(f"the number of local workers must be >= 0, got {n}")
        self.n, self.endpoint, self.deployment = n, endpoint, deployment
        self.pool, self.concurrency, self.mode = pool, concurrency, mode
        self.start_timeout_s = start_timeout_s
        self.id_prefix = id_prefix or f"local{os.getpid()}"
        self.log_dir = log_dir
        self.extra_args = extra_args or []
        self.respawn = respawn
        self.env = env or {}  # extra environment of the workers (e.g. their Zenoh password: never in argv)
        self._slots: list[_Slot] = []
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._supervisor: threading.Thread | None = None

    # -- the processes -----------------------------------------------------------------------------------
    @property
    def procs(self) -> list[subprocess.Popen[bytes]]:
        """The current process of every worker (a respawned worker's new one)."""
        with self._lock:
            return [s.proc for s in self._slots]

    @property
    def ids(self) -> list[str]:
        with self._lock:
            return [s.wid for s in self._slots]

    def pids(self) -> list[int]:
        return [p.pid for p in self.procs]

    def restarts(self) -> dict[str, int]:
        """How often each worker was started again after it exited."""
        with self._lock:
            return {s.wid: s.restarts for s in self._slots}

    def start(self) -> LocalWorkers:
        for _ in range(self.n):
            self.add()
        if self.pool is not None and self.n:
            self.wait_live(self.ids)
        if self.respawn and self._supervisor is None:
            self._supervisor = threading.Thread(
                target=self._supervise, name="etamp-local-workers", daemon=True
            )
            self._supervisor.start()
        return self

    def add(self) -> str:
        """Start one more worker process; return its id (not waiting for it to join)."""
        with self._lock:
            wid = f"{self.id_prefix}-w{len(self._slots)}"
            self._slots.append(_Slot(wid, self._spawn(wid), time.monotonic()))
        return wid

    def _spawn(self, wid: str) -> subprocess.Popen[bytes]:
        cmd = [
            *ETAMP,
            "worker",
            "--connect",
            self.endpoint,
            "--mode",
            self.mode,
            "--deployment",
            self.deployment,
            "--id",
            wid,
            "--concurrency",
            str(self.concurrency),
            "--log-level",
            "WARNING",
            "--parent-pid",
            str(os.getpid()),
            *self.extra_args,
        ]
        out: Any = subprocess.DEVNULL
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            out = open(self.log_dir / f"{wid}.log", "ab")  # noqa: SIM115 - the child owns it
        env = {
            **os.environ,
            **self.env,
            "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])),
        }
        proc = subprocess.Popen(
            cmd, cwd=REPO, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )  # a Ctrl-C in the terminal reaches only the coordinator
        if out is not subprocess.DEVNULL:
            out.close()
        return proc

    def wait_live(self, ids: list[str]) -> None:
        assert self.pool is not None
        deadline = time.monotonic() + self.start_timeout_s
        while True:
            live = {w["id"] for w in self.pool.workers() if w["alive"]}
            if set(ids) <= live:
                self.pool.wait_for_workers(len(live), timeout_s=max(1.0, deadline - time.monotonic()))
                return
            dead = [
                (wid, p.returncode)
                for wid, p in zip(self.ids, self.procs, strict=True)
                if wid in ids and p.poll() is not None
            ]
            if dead:
                raise WorkersUnavailable(
                    f"local worker {dead[0][0]} exited with code {dead[0][1]} before joining "
                    "(run `etamp worker --connect ...` by hand to see why)"
                )
            if time.monotonic() > deadline:
                raise WorkersUnavailable(
                    f"{len(set(ids) - live)} local workers did not join within {self.start_timeout_s:g} s"
                )
            time.sleep(0.05)

    # -- supervision -------------------------------------------------------------------------------------
    def _supervise(self) -> None:
        """Reap exited workers (no zombies) and start them again, with backoff while they keep dying."""
        while not self._stopping.wait(SUPERVISE_S):
            now = time.monotonic()
            with self._lock:
                for slot in self._slots:
                    if self._stopping.is_set():
                        return
                    if slot.restart_at is None:
                        code = slot.proc.poll()
                        if code is None:
                            continue
                        quick = now - slot.started < STABLE_S
                        slot.deaths = slot.deaths + 1 if quick else 1
                        delay = (
                            0.0
                            if slot.deaths <= 1
                            else min(BACKOFF_FIRST_S * 2 ** (slot.deaths - 2), BACKOFF_MAX_S)
                        )
                        slot.restart_at = now + delay
                        log.warning(
                            "local worker %s exited with code %s; starting it again in %.1f s",
                            slot.wid,
                            code,
                            delay,
                        )
                    if now >= slot.restart_at:
                        try:
                            slot.proc = self._spawn(slot.wid)
                        except OSError as exc:  # e.g. out of processes: try again after the next backoff
                            log.error("could not start local worker %s again: %s", slot.wid, exc)
                            slot.deaths += 1
                            slot.restart_at = now + min(BACKOFF_FIRST_S * 2**slot.deaths, BACKOFF_MAX_S)
                            continue
                        slot.started, slot.restart_at = now, None
                        slot.restarts += 1

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM to every worker at once (each drains), SIGKILL to those still there after ``timeout_s``."""
        self._stopping.set()
        if self._supervisor is not None:
            self._supervisor.join(5.0)
        procs = self.procs
        for p in procs:
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout_s
        for p in procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    p.kill()
                p.wait(timeout=5)

    def __enter__(self) -> LocalWorkers:
        try:
            return self.start()
        except BaseException:
            self.stop(timeout_s=2.0)
            raise

    def __exit__(self, *exc: object) -> None:
        self.stop()


@contextlib.contextmanager
def embedded_pool(
    n: int,
    deployment: str = "default",
    *,
    concurrency: int = 1,
    respawn: bool = False,
    security: BusSecurity | None = None,
    packages: Sequence[str] = (),
    **pool_kwargs: Any,
) -> Iterator[tuple[WorkerPool, LocalWorkers]]:
    """A pool on a loopback peer session with ``n`` local workers connected to it (serving the domain
    ``packages`` as well as the built-in families).

    The session admits only peers that know a password made for this pool (Zenoh user/password
    authentication), so another local process cannot join as a worker; ``security`` replaces that."""
    security = security if security is not None else BusSecurity.ephemeral()
    config = coordinator_config(security=security)
    pool = WorkerPool(config=config, deployment=deployment, **pool_kwargs)
    try:
        extra = [*security.worker_args(), *(a for name in packages for a in ("--package", name))]
        with LocalWorkers(
            n,
            listen_endpoint(config),
            deployment,
            pool=pool,
            concurrency=concurrency,
            respawn=respawn,
            extra_args=extra,
            env=security.worker_env(),
        ) as workers:
            yield pool, workers
    finally:
        pool.close()
        security.cleanup()
