"""``mount_dashboard(app)``: the dashboard pages at ``/`` and the Rerun web viewer at ``/viewer/``.

Pages: ``/`` (jobs, submit form, workers) and ``/ui/jobs/{id}`` (one job); their scripts and styles under
``/ui/static/``; ``/ui/config.json`` tells the scripts where recordings are. The viewer opens a URL only
when its path ends in ``.rrd``, so ``/viewer/recordings/{id}.rrd`` redirects to the job's recording (the
iframe gets its absolute URL). The viewer's files are
extracted from the rerun binary into a cache at the first request to ``/viewer/`` (or ahead of time with
``python -m dashboard.viewer fetch``) and served from there, so nothing is loaded from the internet.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool

from dashboard.viewer.cache import Manifest, ensure_viewer, viewer_dir
from dashboard.viewer.extract import ViewerUnavailable

log = logging.getLogger(__name__)

STATIC = Path(__file__).resolve().parent / "static"
_JOB_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
_TYPES = {".wasm": "application/wasm", ".js": "text/javascript", ".html": "text/html; charset=utf-8"}
NO_CACHE = {"Cache-Control": "no-cache"}  # revalidate (ETag) so an upgrade is picked up at once


def mount_dashboard(
    app: FastAPI,
    *,
    recordings_url: str = "/jobs/{id}/recording",
    data_dir: Path | None = None,
    viewer_directory: Path | None = None,
) -> None:
    """Add the dashboard and the viewer to ``app``. ``recordings_url`` is the path template of a job's
    recording (``{id}`` is replaced). The viewer is cached under ``data_dir`` (the service's data
    directory; see ``dashboard.viewer.viewer_dir``) unless ``viewer_directory`` names the directory."""
    if "{id}" not in recordings_url:
        raise ValueError(f"recordings_url must contain '{{id}}', got {recordings_url!r}")
    viewer = _ViewerFiles(viewer_directory, data_dir)

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", headers=NO_CACHE)

    @app.get("/ui/jobs/{job_id}", include_in_schema=False)
    def job_page(job_id: str) -> FileResponse:
        if not _JOB_ID.match(job_id):
            raise HTTPException(404, "no such job page")
        return FileResponse(STATIC / "job.html", headers=NO_CACHE)

    @app.get("/ui/config.json", include_in_schema=False)
    def config() -> dict[str, Any]:
        return {
            "recordings_url": recordings_url,
            "viewer_url": "/viewer/",
            "viewer_recording_url": "/viewer/recordings/{id}.rrd",
            "job_page": "/ui/jobs/{id}",
        }

    @app.get("/ui/viewer.json", include_in_schema=False)
    async def viewer_status() -> dict[str, Any]:
        # the job page asks first, so a missing viewer is a sentence on the page, not JSON in an iframe
        try:
            _, manifest = await run_in_threadpool(viewer.ready)
        except ViewerUnavailable as exc:
            return {"available": False, "detail": str(exc)}
        return {"available": True, "rerun_version": manifest.rerun_version}

    @app.get("/viewer/recordings/{job_id}.rrd", include_in_schema=False)
    def viewer_recording(job_id: str) -> RedirectResponse:
        # the viewer opens a URL only if its path ends in .rrd; the API's recording URL does not
        if not _JOB_ID.match(job_id):
            raise HTTPException(404, f"no recording for {job_id!r}")
        return RedirectResponse(recordings_url.replace("{id}", job_id), status_code=307)

    @app.get("/viewer", include_in_schema=False)
    def viewer_slash(request: Request) -> RedirectResponse:
        # the viewer's index.html loads its files relative to the directory: it needs the slash
        query = f"?{request.url.query}" if request.url.query else ""
        return RedirectResponse(f"/viewer/{query}", status_code=307)

    @app.get("/viewer/{name:path}", include_in_schema=False)
    async def viewer_file(name: str, request: Request) -> Any:
        try:
            directory, manifest = await run_in_threadpool(viewer.ready)
        except ViewerUnavailable as exc:
            log.error("the Rerun web viewer is unavailable: %s", exc)
            return JSONResponse({"detail": f"the Rerun web viewer is unavailable: {exc}"}, status_code=503)
        name = name or "index.html"
        if name == "manifest.json" or name not in manifest.files:  # serve only what was extracted
            raise HTTPException(404, f"the Rerun web viewer has no file {name!r}")
        path = directory / name
        response = FileResponse(
            path, media_type=_TYPES.get(Path(name).suffix), headers=NO_CACHE, stat_result=path.stat()
        )
        if request.headers.get("if-none-match") == response.headers["etag"]:
            # unchanged: spare the browser the 41 MiB wasm on every job page
            return Response(status_code=304, headers={"etag": response.headers["etag"], **NO_CACHE})
        return response

    app.mount("/ui/static", StaticFiles(directory=STATIC), name="dashboard-static")


class _ViewerFiles:
    """The viewer cache, checked once per process (then remembered) and extracted on first use."""

    def __init__(self, directory: Path | None, data_dir: Path | None) -> None:
        self._directory = directory
        self._data_dir = data_dir
        self._ready: tuple[Path, Manifest] | None = None

    def ready(self) -> tuple[Path, Manifest]:
        if self._ready is None:
            directory = self._directory or viewer_dir(data_dir=self._data_dir)
            manifest = ensure_viewer(directory)
            self._ready = (directory, manifest)
        return self._ready
