"""/workers: the workers the coordinators see; /coordinators: the live coordinators."""

from __future__ import annotations

import json
import logging
from datetime import UTC, datetime

from fastapi import APIRouter, HTTPException

from api.schemas import CoordinatorsView, CoordinatorView, ErrorBody, WorkersView
from api.service import ServiceDep
from services.jobs.store import to_json

router = APIRouter(tags=["workers"])
log = logging.getLogger(__name__)


@router.get(
    "/workers",
    response_model=WorkersView,
    responses={503: {"model": ErrorBody, "description": "the worker pool cannot be read"}},
    summary="the worker pool (as the live coordinators see it)",
)
def list_workers(service: ServiceDep) -> WorkersView:
    try:
        workers = [json.loads(to_json(w)) for w in service.workers()]
    except Exception as exc:
        log.exception("reading the worker pool failed")
        raise HTTPException(503, f"the worker pool cannot be read right now: {exc}") from None
    return WorkersView(count=len(workers), workers=workers)


@router.get("/coordinators", response_model=CoordinatorsView, summary="the coordinators that run jobs")
def list_coordinators(service: ServiceDep) -> CoordinatorsView:
    own = service.queue.id if service.queue is not None else None
    items = [
        CoordinatorView(
            id=c.id,
            host=c.host,
            pid=c.pid,
            started_at=datetime.fromtimestamp(c.started_at, tz=UTC),
            last_seen_s=round(c.age_s, 3),
            max_running=c.max_running,
            running=c.running,
            workers_live=sum(1 for w in c.workers if w.get("alive", True) and not w.get("draining", False)),
            in_this_process=c.id == own,
        )
        for c in service.coordinators()
    ]
    return CoordinatorsView(count=len(items), lease_s=service.settings.lease_s, coordinators=items)
