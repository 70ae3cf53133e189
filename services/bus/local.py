"""The embedded default: N local worker processes (``etamp worker``) next to the coordinator.

``LocalWorkers`` spawns ``etamp worker --connect <endpoint> ...`` subprocesses, waits until
the pool sees them live (when given a pool), and stops them with SIGTERM (graceful), then SIGKILL.
``embedded_pool`` is the one-call form used by ``etamp serve`` / ``etamp plan --workers N``: a loopback
peer session, a pool on it and N local workers; ``connected_pool`` joins a router instead.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from services.bus.config import coordinator_config, listen_endpoint
from services.bus.pool import WorkerPool, WorkersUnavailable

REPO = Path(__file__).resolve().parents[2]
# `python -m services.cli` would run the CLI as __main__, whose CliError is not the one subcommands raise
# (their errors would show as tracebacks); importing the module keeps one CliError.
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]


class LocalWorkers:
    """``with LocalWorkers(4, "tcp/127.0.0.1:7447", "default", pool=pool): ...``"""

    def __init__(self, n: int, endpoint: str, deployment: str = "default", *, pool: WorkerPool | None = None,
                 concurrency: int = 1, mode: str = "peer", start_timeout_s: float = 60.0,
                 id_prefix: str | None = None, log_dir: Path | None = None, extra_args: list[str] | None = None) -> None:
        if n < 0:
            raise ValueError(f"the number of local workers must be >= 0, got {n}")
        self.n, self.endpoint, self.deployment = n, endpoint, deployment
        self.pool, self.concurrency, self.mode = pool, concurrency, mode
        self.start_timeout_s = start_timeout_s
        self.id_prefix = id_prefix or f"local{os.getpid()}"
        self.log_dir = log_dir
        self.extra_args = extra_args or []
        self.procs: list[subprocess.Popen[bytes]] = []
        self.ids: list[str] = []

    def start(self) -> LocalWorkers:
        for _ in range(self.n):
            self.add()
        if self.pool is not None and self.n:
            self.wait_live(self.ids)
        return self

    def add(self) -> str:
        """Start one more worker process; return its id (not waiting for it to join)."""
        wid = f"{self.id_prefix}-w{len(self.ids)}"
        cmd = [*ETAMP, "worker", "--connect", self.endpoint, "--mode", self.mode,
               "--deployment", self.deployment, "--id", wid, "--concurrency", str(self.concurrency),
               "--log-level", "WARNING", *self.extra_args]
        out: Any = subprocess.DEVNULL
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            out = open(self.log_dir / f"{wid}.log", "wb")  # noqa: SIM115 - the child owns it
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=out, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)  # a Ctrl-C in the terminal reaches only the coordinator
        if out is not subprocess.DEVNULL:
            out.close()
        self.procs.append(proc)
        self.ids.append(wid)
        return wid

    def wait_live(self, ids: list[str]) -> None:
        assert self.pool is not None
        deadline = time.monotonic() + self.start_timeout_s
        while True:
            live = {w["id"] for w in self.pool.workers() if w["alive"]}
            if set(ids) <= live:
                self.pool.wait_for_workers(len(live), timeout_s=max(1.0, deadline - time.monotonic()))
                return
            dead = [(wid, p.returncode) for wid, p in zip(self.ids, self.procs, strict=True)
                    if wid in ids and p.poll() is not None]
            if dead:
                raise WorkersUnavailable(f"local worker {dead[0][0]} exited with code {dead[0][1]} before joining "
                                         "(run `etamp worker --connect ...` by hand to see why)")
            if time.monotonic() > deadline:
                raise WorkersUnavailable(f"{len(set(ids) - live)} local workers did not join within "
                                         f"{self.start_timeout_s:g} s")
            time.sleep(0.05)

    def pids(self) -> list[int]:
        return [p.pid for p in self.procs]

    def stop(self, timeout_s: float = 10.0) -> None:
        for p in self.procs:
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout_s
        for p in self.procs:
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
def embedded_pool(n: int, deployment: str = "default", *, concurrency: int = 1,
                  **pool_kwargs: Any) -> Iterator[tuple[WorkerPool, LocalWorkers]]:
    """A pool on a loopback peer session with ``n`` local workers connected to it."""
    config = coordinator_config()
    pool = WorkerPool(config=config, deployment=deployment, **pool_kwargs)
    try:
        with LocalWorkers(n, listen_endpoint(config), deployment, pool=pool, concurrency=concurrency) as workers:
            yield pool, workers
    finally:
        pool.close()


@contextlib.contextmanager
def connected_pool(connect: list[str], deployment: str = "default", *, wait_for: int = 0,
                   wait_s: float = 30.0, **pool_kwargs: Any) -> Iterator[WorkerPool]:
    """A pool that is a client of a router (``--connect tcp/router:7447``) and uses the workers found there."""
    pool = WorkerPool(config=coordinator_config(connect=connect), deployment=deployment, **pool_kwargs)
    try:
        if wait_for:
            pool.wait_for_workers(wait_for, timeout_s=wait_s)
        yield pool
    finally:
        pool.close()
