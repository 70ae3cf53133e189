"""The running service's parts in one object, handed to the routes as a dependency."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Request

from api.events import EventHub
from api.settings import Settings
from services.jobs.board import JobBoard
from services.jobs.job_queue import JobQueue, recording_name
from services.jobs.runner_protocol import JobRunner
from services.jobs.store import CoordinatorInfo, JobRecord, JobStore

log = logging.getLogger(__name__)


@dataclass
class Service:
    settings: Settings
    store: JobStore
    hub: EventHub
    board: JobBoard
    queue: JobQueue | None = None  # the coordinator in this process (none with --coordinators 0)
    runner: JobRunner | None = None

    def recording_path(self, record: JobRecord) -> Path:
        """Where the job's recording is: the file the store names, in the shared recordings directory."""
        name = record.recording or recording_name(record.id, 1)
        return self.settings.recordings_path / Path(name).name

    def has_recording(self, record: JobRecord) -> bool:
        return self.recording_path(record).is_file()

    def coordinators(self) -> list[CoordinatorInfo]:
        """Live coordinators: heard from within two leases (this process's own one is always live)."""
        others = self.store.coordinators(max_age_s=2 * self.settings.lease_s)
        if self.queue is None:
            return others
        return [self.queue.info(), *(c for c in others if c.id != self.queue.id)]

    def workers(self) -> list[dict[str, Any]]:
        """The workers the coordinators see (one list: a worker behind one router serves them all).

        This process's own pool is read live; other coordinators' from their last heartbeat. A worker seen
        by several coordinators is listed once, with its evaluations in flight added up."""
        merged: dict[str, dict[str, Any]] = {}
        sources: list[list[dict[str, Any]]] = []
        if self.runner is not None:
            sources.append(self.runner.workers())
        own = self.queue.id if self.queue is not None else None
        for info in self.store.coordinators(max_age_s=2 * self.settings.lease_s):
            if info.id != own:
                sources.append(info.workers)
        for workers in sources:
            for worker in workers:
                wid = str(worker.get("id", "?"))
                if wid not in merged:
                    merged[wid] = dict(worker)
                elif isinstance(worker.get("in_flight"), int):
                    merged[wid]["in_flight"] = int(merged[wid].get("in_flight") or 0) + worker["in_flight"]
        return list(merged.values())


def _service(request: Request) -> Service:
    service: Service = request.app.state.service
    return service


ServiceDep = Annotated[Service, Depends(_service)]


def _existing_job(job_id: str, service: ServiceDep) -> JobRecord:
    record = service.store.get(job_id)
    if record is None:
        raise HTTPException(404, f"no job with id {job_id!r}; GET /jobs lists the jobs")
    return record


JobDep = Annotated[JobRecord, Depends(_existing_job)]
