"""/health: liveness and the queue at a glance; /health/ready: 503 while the service cannot run jobs."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from api.schemas import Health
from api.service import Service, ServiceDep
from services.jobs.store import StoreUnavailable
from services.version import version

router = APIRouter(tags=["health"])
log = logging.getLogger(__name__)


def health_of(service: Service) -> Health:
    """``degraded`` (with the reasons) while no coordinator or no worker is live, or the job store cannot
    write (a full disk): a job submitted now would wait, fail, or not be taken."""
    problems: list[str] = []
    coordinators = []
    live = 0
    jobs: dict[str, int] = {}
    try:
        jobs = service.store.counts()
        coordinators = service.coordinators()
        if not coordinators:
            problems.append(
                "no live coordinator: queued jobs wait until one runs (`etamp coordinator --db URL`, or "
                "`etamp serve` without --coordinators 0)"
            )
    except StoreUnavailable as exc:
        problems.append(f"the job store is unavailable: {exc}")
    unwritable = service.store.writes.problem()  # reads work on a full disk; writes (new jobs) do not
    if unwritable is not None:
        problems.append(unwritable)
    try:
        workers: list[dict[str, Any]] = service.workers() if coordinators else []
        live = sum(1 for w in workers if w.get("alive", True) and not w.get("draining", False))
        if coordinators and live == 0:
            problems.append(
                f"no live worker ({len(workers)} known); jobs cannot evaluate streams until one joins"
            )
    except Exception as exc:
        log.warning("reading the worker pool for /health failed: %s", exc)
        problems.append(f"the worker pool cannot be read: {exc}")
    return Health(
        status="degraded" if problems else "ok",
        version=version(),
        queued=jobs.get("queued", 0),
        running=jobs.get("running", 0),
        max_running=sum(c.max_running for c in coordinators),
        workers_live=live,
        coordinators_live=len(coordinators),
        store=service.store.dialect,
        problems=problems,
        jobs=jobs,
    )


@router.get("/health", response_model=Health, summary="is the service up (always 200 while it answers)")
def health(service: ServiceDep) -> Health:
    return health_of(service)


@router.get(
    "/health/ready",
    response_model=Health,
    responses={503: {"model": Health, "description": "degraded: no live worker, jobs would not run"}},
    summary="readiness probe: 200 when jobs can run, 503 while degraded",
)
def ready(service: ServiceDep) -> Any:
    state = health_of(service)
    if state.status != "ok":
        return JSONResponse(state.model_dump(mode="json"), status_code=503)
    return state
