"""The running service's parts in one object, handed to the routes as a dependency."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from fastapi import Depends, HTTPException, Request

from api.events import EventHub
from api.queue import JobQueue
from api.runner import JobRunner
from api.settings import Settings
from api.store import JobRecord, JobStore


@dataclass
class Service:
    settings: Settings
    runner: JobRunner
    store: JobStore
    hub: EventHub
    queue: JobQueue

    def has_recording(self, job_id: str) -> bool:
        return self.recording_path(job_id).is_file()

    def recording_path(self, job_id: str) -> Path:
        return self.settings.recordings_dir / f"{job_id}.rrd"


def _service(request: Request) -> Service:
    return request.app.state.service


ServiceDep = Annotated[Service, Depends(_service)]


def _existing_job(job_id: str, service: ServiceDep) -> JobRecord:
    record = service.store.get(job_id)
    if record is None:
        raise HTTPException(404, f"no job with id {job_id!r}; GET /jobs lists the jobs")
    return record


JobDep = Annotated[JobRecord, Depends(_existing_job)]
