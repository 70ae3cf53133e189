"""Zenoh transport of stream evaluations: session configs, key expressions, codec, the worker pool.

Typical use by the coordinator::

    from services.bus import embedded_pool, connected_pool

    with embedded_pool(4, "default") as (pool, _workers):      # 4 local worker processes on loopback
        job = pool.bind_job(job_id, scene)                     # a StreamEvaluator for this job
        result = job.submit(EvalRequest(...)).result()

    with connected_pool(["tcp/router:7447"], "default") as pool:   # the workers behind a router
        ...
"""

from services.bus.config import BusConfig, coordinator_config, router_config, worker_config
from services.bus.local import LocalWorkers, connected_pool, embedded_pool
from services.bus.pool import (
    EvaluationError,
    EvaluationLost,
    JobEvaluator,
    PoolClosed,
    PoolError,
    WorkerPool,
    WorkersUnavailable,
)

__all__ = [
    "BusConfig",
    "EvaluationError",
    "EvaluationLost",
    "JobEvaluator",
    "LocalWorkers",
    "PoolClosed",
    "PoolError",
    "WorkerPool",
    "WorkersUnavailable",
    "connected_pool",
    "coordinator_config",
    "embedded_pool",
    "router_config",
    "worker_config",
]
