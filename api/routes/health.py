"""/health: liveness and the queue at a glance."""

from __future__ import annotations

from fastapi import APIRouter

from api.schemas import Health
from api.service import ServiceDep

router = APIRouter(tags=["health"])


def version() -> str:
    try:
        from importlib.metadata import version as dist_version

        return dist_version("etamp")
    except Exception:  # not pip-installed: run from the source tree
        return "0.1.0"


@router.get("/health", response_model=Health, summary="is the service up")
def health(service: ServiceDep) -> Health:
    counts = service.queue.counts()
    return Health(
        status="ok",
        version=version(),
        queued=counts["queued"],
        running=counts["running"],
        max_running=service.settings.max_running,
        jobs=service.store.counts(),
    )
