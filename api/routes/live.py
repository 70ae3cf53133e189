"""/jobs/{id}/live.rrd: a job's Rerun recording, streamed live while the job runs (see api.live).

Open it in any Rerun viewer while the job is queued or running: ``rerun http://HOST:PORT/jobs/ID/live.rrd``,
or the dashboard's job page (the embedded web viewer). The response is the recording from its first byte,
then every chunk as the coordinator writes it, and it ends when the job ends (the last bytes are the
file's footer). After the end it is the finished file, like ``/jobs/{id}/recording``.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import StreamingResponse

from api.live import LiveRelay
from api.schemas import ErrorBody
from api.service import JobDep, ServiceDep

router = APIRouter(tags=["jobs"])

LIVE_HEADERS = {
    "Cache-Control": "no-cache, no-store",
    "X-Accel-Buffering": "no",  # a reverse proxy (nginx) must pass the stream on as it comes
}


def relay_of(request: Request) -> LiveRelay:
    relay = getattr(request.app.state, "live_relay", None)
    if relay is None:
        relay = request.app.state.live_relay = LiveRelay()
    return relay


@router.get(
    "/jobs/{job_id}/live.rrd",
    response_class=StreamingResponse,
    responses={
        200: {
            "description": "the recording (.rrd), streamed as it is written; ends when the job ends",
            "content": {"application/octet-stream": {}},
        },
        404: {"model": ErrorBody, "description": "no such job, recording off, or the job left no recording"},
    },
    summary="watch a job live: its Rerun recording as it is written",
)
async def live_recording(record: JobDep, service: ServiceDep, request: Request) -> StreamingResponse:
    if not service.settings.record:
        raise HTTPException(
            404, "this service writes no recordings (started with --no-record); there is no live view"
        )
    path = service.recording_path(record)
    if record.finished and not path.is_file():
        raise HTTPException(
            404, f"job {record.id} {record.state} without a recording; there is nothing to watch"
        )
    job_id = record.id

    def finished() -> bool:
        current = service.store.get(job_id)
        return current is None or current.finished

    headers = {**LIVE_HEADERS, "X-Etamp-Live": "false" if record.finished else "true"}
    return StreamingResponse(
        relay_of(request).stream(job_id, path, finished),
        media_type="application/octet-stream",
        headers=headers,
    )
