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
from typing import Any

from fastapi import FastAPI

from api import errors
from api.events import EventHub
from api.limits import scene_model
from api.live import LiveRelay
from api.queue import JobQueue
from api.routes import health, jobs, live, preview, progress, tasks, workers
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
            log.info(
                "%d job(s) were running when the service stopped: %s",
                len(changed),
                "re-queued" if settings.on_restart == "requeue" else "marked failed (interrupted)",
            )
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
            progress_interval_s=settings.progress_interval_s,
            max_progress_samples=settings.max_progress_samples,
        )
        app.state.service = Service(settings=settings, runner=runner, store=store, hub=hub, queue=queue)
        queue.start()
        try:
            yield
        finally:
            await asyncio.to_thread(queue.stop, settings.shutdown_grace_s)
            store.close()

    app = FastAPI(
        title="eTAMP job service", version=health.version(), description=DESCRIPTION, lifespan=lifespan
    )
    errors.install(app)
    app.add_middleware(errors.BodyLimit, limit=settings.max_body_bytes)
    app.state.live_relay = LiveRelay()
    for module in (jobs, live, progress, tasks, preview, workers, health):
        app.include_router(module.router)
    _complete_openapi(app)
    from dashboard.mount import mount_dashboard  # after the API routes: the pages never shadow them

    mount_dashboard(app, data_dir=settings.data_dir)
    return app


def _complete_openapi(app: FastAPI) -> None:
    """Make the document say what the API checks: the task union is discriminated by ``family``, so a
    task without it is rejected (spec.py gives it a default, so the generated schema calls it optional);
    and a custom scene must match ``domains.scene.Scene`` when that model exists (spec.py types it dict)."""
    generate = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = generate()
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            for name, component in components.items():
                if name.endswith("Task") and "family" in component.get("properties", {}):
                    required = component.setdefault("required", [])
                    if "family" not in required:
                        required.insert(0, "family")
            model = scene_model()
            if model is not None and "CustomTask" in components and model.__name__ not in components:
                scene = model.model_json_schema(ref_template="#/components/schemas/{model}")
                for def_name, definition in scene.pop("$defs", {}).items():
                    components.setdefault(def_name, definition)
                components[model.__name__] = scene
                description = components["CustomTask"]["properties"]["scene"].get("description")
                components["CustomTask"]["properties"]["scene"] = {
                    "$ref": f"#/components/schemas/{model.__name__}",
                    "description": description,
                }
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
