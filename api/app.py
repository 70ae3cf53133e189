"""The FastAPI application: ``create_app(settings, runner)``.

The store is opened, interrupted jobs recovered and the job slots started when the app starts (its
lifespan), and all of it is stopped when it stops; the runner belongs to the caller, which closes it.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from api import errors, limits, recordings, security
from api.docs import install_docs
from api.events import EventHub
from api.live import LiveRelay
from api.routes import health, jobs, live, preview, progress, tasks, workers
from api.service import Service
from api.settings import Settings
from services.jobs.board import JobBoard
from services.jobs.job_queue import queue_from_settings
from services.jobs.runner_protocol import JobRunner
from services.jobs.store import JobStore, StoreFull, StoreUnavailable
from services.jobs.stores import open_store
from services.version import version

log = logging.getLogger(__name__)

DESCRIPTION = """Submit task-and-motion planning jobs (eTAMP: top-k skeletons + PW-UCT tree search) and
follow them. `POST /jobs` queues a job; `GET /jobs/{id}/events` streams its progress; `GET /jobs/{id}/plan`
and `GET /jobs/{id}/recording` return the plan and the Rerun recording once it is done."""


def create_app(settings: Settings, runner: JobRunner | None) -> FastAPI:
    """``runner`` is None for an HTTP-only service (``--coordinators 0``):
    coordinators elsewhere run the jobs."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = await asyncio.to_thread(
            open_store, settings.db or settings.db_path, password=settings.db_secret
        )
        if not store.shared:  # the one owner of the file: what was running belongs to a stopped service
            changed = store.recover(settings.on_restart, time.time(), max_attempts=settings.max_attempts)
            if changed:
                log.info(
                    "%d job(s) were running when the service stopped: %s",
                    len(changed),
                    "re-queued" if settings.on_restart == "requeue" else "marked failed (interrupted)",
                )
            if changed and settings.record:
                # the files of jobs that end here lack the footer (the service died while writing): close them
                paths = [_recording_of(settings, store, job_id) for job_id in changed]
                threading.Thread(
                    target=_close_partials, args=(paths,), name="etamp-close-recordings", daemon=True
                ).start()
        threading.Thread(target=_warm_up, name="etamp-warm-up", daemon=True).start()
        hub = EventHub()
        hub.bind(asyncio.get_running_loop())
        queue = None
        if runner is not None and settings.coordinators > 0:
            queue = queue_from_settings(store, runner, settings)
        board = JobBoard(store, hub, queue=queue, max_attempts=settings.max_attempts)
        app.state.service = Service(
            settings=settings, store=store, hub=hub, board=board, queue=queue, runner=runner
        )
        board.start()
        if queue is not None:
            queue.start()
        try:
            yield
        finally:
            if queue is not None:
                await asyncio.to_thread(queue.stop, settings.shutdown_grace_s)
            board.stop()
            store.close()

    app = FastAPI(
        title="eTAMP job service",
        version=version(),
        description=DESCRIPTION,
        lifespan=lifespan,
        docs_url=None,  # served by install_docs, from local files instead of a CDN
        redoc_url=None,
    )
    app.state.settings = settings
    errors.install(app)
    app.add_exception_handler(StoreUnavailable, _store_unavailable)
    # the last added runs first: the host check, then the body limit, then the cross-site rule and the token
    app.add_middleware(security.AccessGuard, settings=settings)
    app.add_middleware(errors.BodyLimit, limit=settings.max_body_bytes)
    app.add_middleware(security.HostGuard, allowed_hosts=security.allowed_hosts(settings), www_redirect=False)
    app.state.live_relay = LiveRelay()
    for module in (jobs, live, progress, tasks, preview, workers, health, security):
        app.include_router(module.router)
    install_docs(app)
    _document_bearer_token(app)
    from dashboard.mount import mount_dashboard  # after the API routes: the pages never shadow them

    mount_dashboard(app, data_dir=settings.data_dir)
    return app


def _document_bearer_token(app: FastAPI) -> None:
    """The OpenAPI document names the API token that ``security.AccessGuard`` (a middleware, which FastAPI
    does not see) asks for, when the service has one."""
    generate = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = generate()
            schema.setdefault("components", {})["securitySchemes"] = {
                "bearer": {
                    "type": "http",
                    "scheme": "bearer",
                    "description": "the service's API token (etamp serve --token-file / ETAMP_TOKEN), "
                    "when it has one",
                }
            }
            schema["security"] = [
                {},
                {"bearer": []},
            ]  # optional: a loopback service without a token needs none
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way to extend the schema


async def _store_unavailable(request: Request, exc: Exception) -> JSONResponse:
    """503 while the database cannot be reached; 507 Insufficient Storage while its disk is full (nothing
    was changed: the request may be sent again once space is freed)."""
    log.warning("%s %s: %s", request.method, request.url.path, exc)
    if isinstance(exc, StoreFull):
        return JSONResponse(
            status_code=507,
            content={"detail": f"the job store cannot write, so nothing was changed: {exc}"},
            headers={"Retry-After": "10"},
        )
    return JSONResponse(
        status_code=503,
        content={"detail": f"the job store is unavailable: {exc}"},
        headers={"Retry-After": "2"},
    )


def _recording_of(settings: Settings, store: JobStore, job_id: str) -> Path:
    record = store.get(job_id)
    name = record.recording if record is not None and record.recording else f"{job_id}.rrd"
    return settings.recordings_path / name


def _close_partials(paths: list[Path]) -> None:
    for path in paths:
        if path.is_file() and not recordings.is_complete(path):
            closed = recordings.close_partial(path)
            log.info(
                "recording %s of an interrupted job: %s", path.name, "closed" if closed else "left partial"
            )


def _warm_up() -> None:
    try:
        limits.warm_up()
    except Exception:  # only a speed-up of the first check; the check itself reports real problems
        log.exception("warming up the submission checks failed")
