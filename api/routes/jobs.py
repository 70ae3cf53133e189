"""/jobs: submit, list, inspect, follow (server-sent events), cancel, and fetch a job's plan and recording."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Body, Header, HTTPException, Query, Response
from fastapi.responses import FileResponse, JSONResponse
from fastapi.sse import EventSourceResponse, ServerSentEvent
from pydantic import BaseModel, ConfigDict

from api.errors import validation_response
from api.limits import check_job
from api.recordings import is_complete
from api.schemas import ErrorBody, JobCreated, JobPage, JobView, ValidationErrorBody, job_view, links_for
from api.service import JobDep, Service, ServiceDep
from api.strict_route import StrictJsonRoute
from services.coordinator.spec import JobSpec
from services.jobs.board import JobFinished, JobNotFound
from services.jobs.store import JobRecord, JobStateName

router = APIRouter(prefix="/jobs", tags=["jobs"], route_class=StrictJsonRoute)
EVENT_SILENCE_S = 5.0  # an event stream re-reads its job after this long without an event


# FastAPI's ``responses``: status -> OpenAPI fields
Responses = dict[int | str, dict[str, Any]]
NOT_FOUND: Responses = {404: {"model": ErrorBody, "description": "no such job"}}
INVALID: Responses = {
    422: {"model": ValidationErrorBody, "description": "invalid request; each problem names its field"}
}
STORE: Responses = {
    503: {"model": ErrorBody, "description": "the job store is unreachable; nothing was changed"},
    507: {"model": ErrorBody, "description": "the job store's disk is full; nothing was changed"},
}


def view(service: Service, record: JobRecord) -> JobView:
    live = service.board.live_progress(record.id) if record.state == "running" else None
    return job_view(
        record,
        live_progress=live,
        has_recording=service.has_recording(record),
        cancel_requested=record.cancel_requested,
        live=service.settings.record,
    )


@router.post(
    "",
    status_code=202,
    response_model=JobCreated,
    responses={**INVALID, **STORE, 413: {"model": ErrorBody, "description": "request body too large"}},
    summary="submit a planning job",
)
def submit_job(spec: JobSpec, service: ServiceDep, response: Response) -> Any:
    errors = check_job(spec, service.settings)  # FastAPI checked the schema; these need the settings
    if errors:
        return validation_response(errors)
    record = service.board.submit(spec)
    response.headers["Location"] = f"/jobs/{record.id}"
    return JobCreated(
        id=record.id,
        state=record.state,
        links=links_for(record, has_recording=False, live=service.settings.record),
    )


@router.get("", response_model=JobPage, responses=INVALID, summary="list jobs, newest first")
def list_jobs(
    service: ServiceDep,
    state: Annotated[
        list[JobStateName] | None, Query(description="only jobs in these states (repeatable)")
    ] = None,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    offset: Annotated[int, Query(ge=0, le=2**31)] = 0,
    cursor: Annotated[
        str | None, Query(pattern=r"^[0-9]{1,18}$", description="next_cursor of the previous page")
    ] = None,
) -> JobPage:
    page = service.store.list(
        states=state or (), limit=limit, offset=offset, before=int(cursor) if cursor is not None else None
    )
    return JobPage(
        items=[view(service, r) for r in page.items],
        total=page.total,
        limit=limit,
        offset=0 if cursor is not None else offset,
        next_cursor=None if page.next_cursor is None else str(page.next_cursor),
    )


@router.get("/{job_id}", response_model=JobView, responses=NOT_FOUND, summary="a job's state and progress")
def get_job(record: JobDep, service: ServiceDep) -> JobView:
    return view(service, record)


class CancelRequest(BaseModel):
    """The body of a cancel: an empty JSON object (its Content-Type is what matters, see the description)."""

    model_config = ConfigDict(extra="forbid")


@router.post(
    "/{job_id}/cancel",
    response_model=JobView,
    responses={
        **NOT_FOUND,
        **STORE,
        409: {"model": ErrorBody, "description": "the job already finished"},
        415: {"model": ErrorBody, "description": "neither a JSON body nor an X-Requested-With header"},
    },
    summary="cancel a queued or running job",
    description=(
        "Send `{}` with `Content-Type: application/json` (or any body with an `X-Requested-With` header): a "
        "plain form or text POST, which another web site can make a browser send, is refused."
    ),
)
def cancel_job(
    record: JobDep, service: ServiceDep, body: Annotated[CancelRequest | None, Body()] = None
) -> JobView:
    try:
        updated = service.board.cancel(record.id)
    except JobNotFound:
        raise HTTPException(404, f"no job with id {record.id!r}") from None
    except JobFinished as exc:
        raise HTTPException(409, str(exc)) from None
    return view(service, updated)


@router.get(
    "/{job_id}/plan",
    responses={
        200: {
            "description": "the plan file (as written by `etamp plan --out`)",
            "content": {"application/json": {}},
        },
        **NOT_FOUND,
        409: {"model": ErrorBody, "description": "the job ended without a plan"},
    },
    summary="the job's plan",
)
def get_plan(record: JobDep, service: ServiceDep) -> Any:
    if record.has_plan:
        plan = service.store.get_plan(record.id)
        if plan is not None:
            return JSONResponse(plan)
    if record.state in ("queued", "running"):
        raise HTTPException(
            404,
            f"job {record.id} is {record.state} and has no plan yet; "
            f"follow {links_for(record, has_recording=False).events}",
        )
    reason = f": {record.reason}" if record.reason else ""
    raise HTTPException(409, f"job {record.id} {record.state} without a plan{reason}")


@router.get(
    "/{job_id}/recording",
    response_class=FileResponse,
    responses={
        200: {"description": "the Rerun recording (.rrd)", "content": {"application/octet-stream": {}}},
        **NOT_FOUND,
    },
    summary="the job's Rerun recording",
)
def get_recording(record: JobDep, service: ServiceDep) -> FileResponse:
    path = service.recording_path(record)
    if not path.is_file():
        detail = (
            f"job {record.id} has no recording yet ({record.state})"
            if record.state in ("queued", "running")
            else f"job {record.id} has no recording (recording off, or the job ended before writing one)"
        )
        raise HTTPException(404, detail)
    return FileResponse(
        path,
        media_type="application/octet-stream",
        filename=f"{record.id}.rrd",
        # true only for a finished job's file with its footer: a killed service's file lacks one until the
        # next start closes it (api.recordings.close_partial)
        headers={"X-Etamp-Complete": "true" if record.finished and is_complete(path) else "false"},
    )


@router.get(
    "/{job_id}/events",
    response_class=EventSourceResponse,
    responses={  # the route's media type is text/event-stream; its 404 is JSON
        404: {
            "description": "no such job",
            "content": {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}},
        }
    },
    summary="follow a job: server-sent events until it ends",
    description=(
        "Events: `snapshot` (the job as it is on connecting), `state` (it started), `progress` (the "
        "coordinator's newest progress, throttled), and a final `end` with the finished job; then the "
        "stream closes. A client that connects after the end gets `end` at once. Progress events that "
        "were stored in the job's progress history (`GET /jobs/{id}/progress`) carry its `seq` as their "
        "id: a client that reconnects with `Last-Event-ID` (browsers do it by themselves) first gets the "
        "stored samples it missed, as `progress` events, then the stream goes on."
    ),
)
async def job_events(
    record: JobDep,
    service: ServiceDep,
    last_event_id: Annotated[
        str | None, Header(description="resume after this event (the id of the last progress event seen)")
    ] = None,
) -> AsyncIterator[ServerSentEvent]:
    with service.hub.subscribe(record.id) as sub:
        # read the state after subscribing: an end between the two is then in the subscription
        current = await asyncio.to_thread(service.store.get, record.id) or record
        replayed = 0
        resume = _event_id(last_event_id)
        if resume is not None:
            history = await asyncio.to_thread(
                service.store.progress_history, record.id, current.attempts, after=resume
            )
            for sample in history:
                replayed = sample.seq
                yield ServerSentEvent(event="progress", data=sample.to_json(), id=str(sample.seq))
        if current.finished:
            yield ServerSentEvent(event="end", data=view(service, current).model_dump(mode="json"))
            return
        yield ServerSentEvent(
            event="snapshot", data=view(service, current).model_dump(mode="json"), retry=2000
        )
        while True:
            event = await sub.get(timeout=EVENT_SILENCE_S)
            if event is None:
                # nothing heard for a while: a signal may have been lost (a coordinator elsewhere, a dropped
                # database connection); the store says whether the job ended meanwhile
                latest = await asyncio.to_thread(service.store.get, record.id)
                if latest is not None and latest.finished:
                    yield ServerSentEvent(event="end", data=view(service, latest).model_dump(mode="json"))
                    return
                continue
            if event.kind == "closed":  # the service is stopping; the client reconnects to the next one
                return
            if event.kind == "end":
                final = await asyncio.to_thread(service.store.get, record.id) or current
                yield ServerSentEvent(event="end", data=view(service, final).model_dump(mode="json"))
                return
            if event.id is not None and event.id <= replayed:
                continue  # sent already, from the stored history
            yield ServerSentEvent(
                event=event.kind, data=event.data, id=None if event.id is None else str(event.id)
            )


MAX_EVENT_ID_DIGITS = 18  # a sample's seq is a 64-bit integer of the store: 18 digits always fit


def _event_id(raw: str | None) -> int | None:
    """A Last-Event-ID this service sent (a sample's seq: ASCII digits that fit the store's 64-bit
    integers); anything else (20 digits, 2**63, a non-ASCII digit) starts the stream afresh."""
    text = (raw or "").strip()
    if not text or len(text) > MAX_EVENT_ID_DIGITS or not (text.isascii() and text.isdigit()):
        return None
    return int(text)
