"""The FastAPI application: ``create_app(settings, runner)``.

The store is opened, interrupted jobs recovered and the job slots started when the app starts (its
lifespan), and all of it is stopped when it stops; the runner belongs to the caller, which closes it.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from api import errors
from api.events import EventHub
from api.queue import JobQueue
from api.routes import health, jobs, tasks, workers
from api.runner import JobRunner
from api.service import Service
from api.settings import Settings
from api.store import JobStore

log = logging.getLogger(__name__)

DESCRIPTION = """Submit task-and-motion planning jobs (eTAMP: top-k skeletons + PW-UCT tree search) and
follow them. `POST /jobs` queues a job; `GET /jobs/{id}/events` streams its progress; `GET /jobs/{id}/plan`
and `GET /jobs/{id}/recording` return the plan and the Rerun recording once it is done."""


def create_app(settings: Settings, runner: JobRunner) -> FastAPI:
    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = JobStore(settings.db_path)
        changed = store.recover(settings.on_restart, time.time())
        if changed:
            log.info("%d job(s) were running when the service stopped: %s", len(changed),
                     "re-queued" if settings.on_restart == "requeue" else "marked failed (interrupted)")
        hub = EventHub()
        hub.bind(asyncio.get_running_loop())
        queue = JobQueue(
            store,
            runner,
            hub,
            max_running=settings.max_running,
            recordings_dir=settings.recordings_dir if settings.record else None,
            persist_interval_s=settings.persist_interval_s,
            event_interval_s=settings.event_interval_s,
        )
        app.state.service = Service(settings=settings, runner=runner, store=store, hub=hub, queue=queue)
        queue.start()
        try:
            yield
        finally:
            await asyncio.to_thread(queue.stop, settings.shutdown_grace_s)
            store.close()

    app = FastAPI(title="eTAMP job service", version=health.version(), description=DESCRIPTION, lifespan=lifespan)
    errors.install(app)
    app.add_middleware(errors.BodyLimit, limit=settings.max_body_bytes)
    for module in (jobs, tasks, workers, health):
        app.include_router(module.router)
    return app
