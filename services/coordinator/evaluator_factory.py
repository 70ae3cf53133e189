"""Where a job's streams are evaluated: in this process, on local worker processes, or on remote workers."""

from __future__ import annotations

import argparse
import logging
import secrets
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from services.planner.evaluation import StreamEvaluator

EvaluatorFactory = Callable[[dict[str, Any]], StreamEvaluator]
log = logging.getLogger("etamp.coordinator.workers")
READINESS_POLL_S = 0.5


def add_worker_grace_argument(parser: argparse.ArgumentParser) -> None:
    """``--worker-grace SECONDS`` for the commands that run a coordinator (etamp serve, etamp coordinator)."""
    from services.bus.dispatcher import DEFAULT_NO_WORKER_GRACE_S, DEFAULT_ROUTER_GRACE_S

    parser.add_argument(
        "--worker-grace",
        type=float,
        metavar="SECONDS",
        help="how long a job's evaluations wait for a live worker before they fail (default "
        f"{DEFAULT_NO_WORKER_GRACE_S:g}: twice the workers' --router-grace of {DEFAULT_ROUTER_GRACE_S:g} s, "
        "so a router outage they ride out fails no job)",
    )


def worker_grace_option(args: argparse.Namespace) -> dict[str, float]:
    """The runner option for ``--worker-grace`` (none when not given); ValueError when it is not positive."""
    grace = getattr(args, "worker_grace", None)
    if grace is None:
        return {}
    if not grace > 0:
        raise ValueError(f"--worker-grace must be a positive number of seconds, got {grace:g}")
    return {"worker_grace_s": float(grace)}


@contextmanager
def evaluator_factory(
    *, workers: int = 0, connect: str | None = None, deployment: str = "default", packages: Sequence[str] = ()
) -> Iterator[EvaluatorFactory]:
    """Yield ``scene -> evaluator``.

    - no ``connect`` and ``workers == 0``: in this process, synchronous and deterministic (in the world the
      job's preparation built, where it built one: see ``InProcessWorlds``);
    - no ``connect`` and ``workers > 0``: start that many local worker processes on loopback (embedded);
    - ``connect``: the workers of ``deployment`` reachable through that Zenoh router (waiting for ``workers``
      of them before the first job, at least one).

    ``packages``: domain packages the local workers serve (besides the built-in families).
    """
    if connect is None and workers == 0:
        from services.coordinator.in_process_worlds import InProcessWorlds

        yield InProcessWorlds()  # run_pipeline evaluates in the world the job's preparation built, if any
        return
    with worker_pool(workers=workers, connect=connect, deployment=deployment, packages=packages) as pool:
        if connect is not None:
            pool.wait_for_workers(max(workers, 1), timeout_s=60.0)
        yield lambda scene: pool.bind_job(f"job-{secrets.token_hex(4)}", scene)


@contextmanager
def worker_pool(
    *,
    workers: int = 0,
    connect: str | None = None,
    deployment: str = "default",
    respawn: bool = False,
    security: Any | None = None,
    packages: Sequence[str] = (),
    worker_grace_s: float | None = None,
) -> Iterator[Any]:
    """A WorkerPool: with ``connect`` a client of that router (``security``: TLS and credentials), else a
    loopback peer with ``workers`` local worker processes (at least one) that this context starts and stops
    (and starts again when one dies, with ``respawn``). ``worker_grace_s``: how long evaluations wait for a
    live worker before they fail (default: twice the workers' router grace).

    With ``connect`` nothing waits for the workers: they join whenever they start, and the log says when the
    pool is ready (``workers``, at least one, have joined) and when it has none any more."""
    from services.bus.pool import connected_pool
    from services.coordinator.local_workers import embedded_pool

    grace: dict[str, Any] = {} if worker_grace_s is None else {"no_worker_grace_s": worker_grace_s}
    if connect is not None:
        with connected_pool([connect], deployment, security=security, **grace) as pool:
            stop = threading.Event()
            reporter = threading.Thread(
                target=report_readiness,
                args=(pool, max(workers, 1), connect, stop),
                name="etamp-readiness",
                daemon=True,
            )
            reporter.start()
            try:
                yield pool
            finally:
                stop.set()
                reporter.join(2.0)
    else:
        with embedded_pool(max(workers, 1), deployment, respawn=respawn, packages=packages, **grace) as (
            pool,
            _local,
        ):
            yield pool


def report_readiness(pool: Any, expected: int, connect: str, stop: threading.Event) -> None:
    """Log when the pool's workers reach ``expected`` (or at least one), and when it has none any more."""
    deployment = pool.deployment
    hint = f"start `etamp worker --connect {connect} --deployment {deployment}`"
    log.info("waiting for workers of deployment %r at %s (%s)", deployment, connect, hint)
    told = 0  # the number of ready workers last reported: 0, 1 (some) or expected
    while not stop.wait(READINESS_POLL_S):
        ready = len(pool.wait_for_workers(0, timeout_s=0))
        level = 0 if ready == 0 else (expected if ready >= expected else 1)
        if level == told:
            continue
        if level == 0:
            log.warning("no live workers in deployment %r now: waiting for workers (%s)", deployment, hint)
        elif level < expected:
            log.info(
                "ready: %d worker%s of deployment %r (waiting for %d in all)",
                ready,
                "" if ready == 1 else "s",
                deployment,
                expected,
            )
        else:
            log.info("ready: %d worker%s of deployment %r", ready, "" if ready == 1 else "s", deployment)
        told = level
