"""/jobs/{id}/progress: a job's stored progress history, to draw its whole curve at any time."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from pydantic import BaseModel, Field

from api.schemas import ErrorBody
from api.service import JobDep, ServiceDep
from services.jobs.history import ProgressSampler
from services.jobs.store import JobStateName

router = APIRouter(tags=["jobs"])

MAX_PAGE = 5000


class ProgressHistory(BaseModel):
    job_id: str
    state: JobStateName
    attempt: int = Field(
        description="the run the samples belong to (more than 1 after a re-queue on restart)"
    )
    interval_s: float = Field(description="least time between two samples (longer budgets sample sparser)")
    samples: list[dict[str, Any]] = Field(
        description="oldest first; each has `seq` (the id of the SSE progress event that carried it), "
        "`elapsed_s` and the progress report's scalar fields (iterations, tree_nodes, best_reward, ...)"
    )
    next_after: int = Field(
        description="pass as ?after= to get only newer samples (the last seq, or the given after)"
    )
    complete: bool = Field(description="the job has ended: no sample will follow")


@router.get(
    "/jobs/{job_id}/progress",
    response_model=ProgressHistory,
    responses={404: {"model": ErrorBody, "description": "no such job"}},
    summary="a job's progress history (throttled samples of its whole run)",
)
def get_progress(
    record: JobDep,
    service: ServiceDep,
    after: Annotated[int, Query(ge=0, le=2**62, description="only samples with a greater seq")] = 0,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = MAX_PAGE,
) -> ProgressHistory:
    samples = service.store.progress_history(record.id, record.attempts, after=after, limit=limit)
    settings = service.settings
    sampler = ProgressSampler(
        float(record.spec.get("budget_s", 0) or 0),
        min_interval_s=settings.progress_interval_s,
        max_samples=settings.max_progress_samples,
    )
    return ProgressHistory(
        job_id=record.id,
        state=record.state,
        attempt=record.attempts,
        interval_s=sampler.interval_s,
        samples=[s.to_json() for s in samples],
        next_after=samples[-1].seq if samples else after,
        complete=record.finished and len(samples) < limit,
    )
