"""Request and response shapes of the HTTP API, apart from the stored records (services.jobs.store.JobRecord).

The request body of POST /jobs is ``services.coordinator.spec.JobSpec`` itself (one definition shared with
the CLI and the coordinator); everything here is what the API answers.
"""

from __future__ import annotations

import time
from datetime import UTC, datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from services.coordinator.spec import JobSpec
from services.jobs.store import JobRecord, JobStateName


class ErrorBody(BaseModel):
    detail: str = Field(description="what went wrong and how to fix it")


class FieldError(BaseModel):
    loc: list[str | int]
    msg: str
    type: str


class ValidationErrorBody(BaseModel):
    detail: list[FieldError]
    message: str = Field(description="all problems in one line, each naming its field")


class Progress(BaseModel):
    """The newest progress report of the coordinator. Keys not listed here are passed through as is."""

    model_config = ConfigDict(extra="allow")
    phase: str | None = Field(None, description="skeletons | search | ...")
    iterations: int | None = None
    tree_nodes: int | None = None
    evaluations: int | None = None
    skeletons_tried: int | None = None
    best_cost: float | None = None
    best_reward: float | None = None
    elapsed_s: float | None = None
    busy_workers: int | None = None


class JobLinks(BaseModel):
    self: str
    events: str
    cancel: str
    plan: str | None = Field(None, description="set once the job has a plan")
    recording: str | None = Field(None, description="set once the recording file exists")
    live: str | None = Field(
        None,
        description="while the job is queued or running (and recordings are on): "
        "its recording streamed live, the URL a Rerun viewer opens "
        "(`rerun <service URL>/jobs/{id}/live.rrd`)",
    )
    progress: str = Field(description="the job's stored progress history (the whole curve)")


class JobResultSummary(BaseModel):
    cost: float | None = None
    actions: int | None = Field(None, description="number of actions in the plan")


class JobView(BaseModel):
    id: str
    state: JobStateName
    family: str
    spec: JobSpec
    progress: Progress
    reason: str | None = Field(None, description="why it failed or was cancelled, and what to try")
    warning: str | None = Field(
        None,
        description="a succeeded job whose search stopped early (e.g. the workers became unreachable): why",
    )
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    elapsed_s: float | None = Field(None, description="running time so far (or in total, once finished)")
    attempts: int = Field(description="how many times it started (more than 1 after a re-queue on restart)")
    result: JobResultSummary | None = None
    cancel_requested: bool = Field(False, description="a cancel was asked for and the job is stopping")
    coordinator: str | None = Field(None, description="the coordinator that runs (or last ran) the job")
    links: JobLinks


class JobCreated(BaseModel):
    id: str
    state: JobStateName
    links: JobLinks


class JobPage(BaseModel):
    items: list[JobView]
    total: int = Field(description="jobs matching the filter")
    limit: int
    offset: int
    next_cursor: str | None = Field(None, description="pass as ?cursor= for the next (older) page")


class TaskFamily(BaseModel):
    family: str
    description: str
    parameters: dict[str, Any] = Field(description="JSON schema of the task object for this family")
    example: dict[str, Any]


class TasksView(BaseModel):
    families: list[TaskFamily]
    job_parameters: dict[str, Any] = Field(description="JSON schema of the whole POST /jobs body")
    scene_schema: dict[str, Any] = Field(description="JSON schema of a custom task's scene")
    limits: dict[str, Any]


class WorkersView(BaseModel):
    count: int
    workers: list[dict[str, Any]]


class CoordinatorView(BaseModel):
    id: str
    host: str
    pid: int
    started_at: datetime
    last_seen_s: float = Field(description="seconds since its last heartbeat")
    max_running: int
    running: list[str] = Field(description="ids of the jobs it runs")
    workers_live: int
    in_this_process: bool = Field(description="the coordinator inside this API process")


class CoordinatorsView(BaseModel):
    count: int
    lease_s: float = Field(description="a coordinator silent for two leases is no longer listed")
    coordinators: list[CoordinatorView]


class Health(BaseModel):
    status: Literal["ok", "degraded"] = Field(description="degraded: no live worker (see problems)")
    version: str
    queued: int
    running: int
    max_running: int = Field(description="jobs that can run at once, all live coordinators together")
    workers_live: int = Field(description="workers that can take evaluations now")
    coordinators_live: int = Field(0, description="coordinators that run jobs (this process's and others')")
    store: Literal["sqlite", "postgresql"] = Field("sqlite", description="the job store's kind")
    problems: list[str] = Field(default_factory=list, description="why the service is degraded")
    jobs: dict[str, int] = Field(description="jobs in the store by state")


def _time(value: float) -> datetime:
    return datetime.fromtimestamp(value, tz=UTC)


def _ts(value: float | None) -> datetime | None:
    return None if value is None else _time(value)


def links_for(record: JobRecord, *, has_recording: bool, live: bool = False) -> JobLinks:
    """``live``: recordings are on (the live link is then given while the job is queued or running)."""
    base = f"/jobs/{record.id}"
    return JobLinks(
        self=base,
        events=f"{base}/events",
        cancel=f"{base}/cancel",
        plan=f"{base}/plan" if record.has_plan else None,
        recording=f"{base}/recording" if has_recording else None,
        live=f"{base}/live.rrd" if live and not record.finished else None,
        progress=f"{base}/progress",
    )


def job_view(
    record: JobRecord,
    *,
    live_progress: dict[str, Any] | None = None,
    has_recording: bool = False,
    cancel_requested: bool = False,
    live: bool = False,
) -> JobView:
    if record.started_at is None:
        elapsed = None
    else:
        elapsed = round((record.finished_at or time.time()) - record.started_at, 3)
    result = None
    if record.state == "succeeded" or record.summary.keys() & {"cost", "actions"}:
        result = JobResultSummary(**{k: record.summary.get(k) for k in ("cost", "actions")})
    return JobView(
        id=record.id,
        state=record.state,
        family=str(record.spec.get("task", {}).get("family", "?")),
        spec=_spec(record.spec),
        progress=_progress(live_progress if live_progress is not None else record.progress),
        reason=record.reason,
        warning=record.summary.get("warning") if isinstance(record.summary.get("warning"), str) else None,
        created_at=_time(record.created_at),
        started_at=_ts(record.started_at),
        finished_at=_ts(record.finished_at),
        elapsed_s=elapsed,
        attempts=record.attempts,
        result=result,
        cancel_requested=cancel_requested and not record.finished,
        coordinator=record.coordinator,
        links=links_for(record, has_recording=has_recording, live=live),
    )


def _spec(raw: dict[str, Any]) -> JobSpec:
    try:
        return JobSpec.model_validate(raw)
    except ValidationError:  # stored by an older version of the spec: show it rather than fail the request
        return JobSpec.model_construct(**raw)


def _progress(raw: dict[str, Any]) -> Progress:
    try:
        return Progress.model_validate(raw)
    except ValidationError:  # a runner reported an odd type: show it as is rather than fail the request
        return Progress.model_construct(**raw)
