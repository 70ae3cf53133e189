"""/workers: the coordinator's worker pool."""

from __future__ import annotations

import json
import logging

from fastapi import APIRouter, HTTPException

from api.schemas import ErrorBody, WorkersView
from api.service import ServiceDep
from api.store import to_json

router = APIRouter(tags=["workers"])
log = logging.getLogger(__name__)


@router.get(
    "/workers",
    response_model=WorkersView,
    responses={503: {"model": ErrorBody, "description": "the worker pool cannot be read"}},
    summary="the worker pool",
)
def list_workers(service: ServiceDep) -> WorkersView:
    try:
        workers = [json.loads(to_json(w)) for w in service.runner.workers()]
    except Exception as exc:
        log.exception("reading the worker pool failed")
        raise HTTPException(503, f"the worker pool cannot be read right now: {exc}") from None
    return WorkersView(count=len(workers), workers=workers)
