"""Where a job's streams are evaluated: in this process, on local worker processes, or on remote workers."""

from __future__ import annotations

import secrets
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from services.planner.evaluation import StreamEvaluator

EvaluatorFactory = Callable[[dict[str, Any]], StreamEvaluator]


@contextmanager
def evaluator_factory(
    *, workers: int = 0, connect: str | None = None, deployment: str = "default", packages: Sequence[str] = ()
) -> Iterator[EvaluatorFactory]:
    """Yield ``scene -> evaluator``.

    - no ``connect`` and ``workers == 0``: in this process, synchronous and deterministic;
    - no ``connect`` and ``workers > 0``: start that many local worker processes on loopback (embedded);
    - ``connect``: the workers of ``deployment`` reachable through that Zenoh router.

    ``packages``: domain packages the local workers serve (besides the built-in families).
    """
    if connect is None and workers == 0:
        from services.coordinator.in_process_worlds import LocalWorldEvaluator

        yield lambda scene: LocalWorldEvaluator(scene)
        return
    with worker_pool(workers=workers, connect=connect, deployment=deployment, packages=packages) as pool:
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
) -> Iterator[Any]:
    """A WorkerPool: with ``connect`` a client of that router (``security``: TLS and credentials), else a
    loopback peer with ``workers`` local worker processes (at least one) that this context starts and stops
    (and starts again when one dies, with ``respawn``)."""
    from services.bus.pool import connected_pool
    from services.coordinator.local_workers import embedded_pool

    if connect is not None:
        with connected_pool(
            [connect], deployment, wait_for=max(workers, 0), wait_s=30.0, security=security
        ) as pool:
            yield pool
    else:
        with embedded_pool(max(workers, 1), deployment, respawn=respawn, packages=packages) as (pool, _local):
            yield pool
