"""Zenoh transport of stream evaluations: session configs, key expressions, codec, the worker pool.

Typical use by the coordinator::

    from services.bus import connected_pool

    with connected_pool(["tcp/router:7447"], "default") as pool:   # the workers behind a router
        job = pool.bind_job(job_id, scene)                         # a StreamEvaluator for this job
        result = job.submit(EvalRequest(...)).result()

Local worker processes (the embedded default) are started by the coordinator:
``services.coordinator.local_workers.embedded_pool``.
"""

from services.bus.config import BusConfig, coordinator_config, router_config, worker_config
from services.bus.pool import (
    EvaluationError,
    EvaluationLost,
    JobEvaluator,
    PoolClosed,
    PoolError,
    WorkerPool,
    WorkersUnavailable,
    connected_pool,
)

__all__ = [
    "BusConfig",
    "EvaluationError",
    "EvaluationLost",
    "JobEvaluator",
    "PoolClosed",
    "PoolError",
    "WorkerPool",
    "WorkersUnavailable",
    "connected_pool",
    "coordinator_config",
    "router_config",
    "worker_config",
]
