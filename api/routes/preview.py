"""/tasks/preview: a task's scene as a Rerun recording, to look at (and check) before submitting the job.

``POST /tasks/preview`` takes the ``task`` object of a job (any family: a custom scene, or transport with
its bodies and seed) and checks it as a submission would, then also as the planner would (overlapping or
floating bodies, regions out of reach): a problem is a 422 naming its field. A good task answers with the
URL of a small recording of its scene (``/tasks/previews/<digest>.rrd``), which the dashboard opens in its
embedded viewer. Previews are cached by content (the same task gives the same URL) and the newest
``KEEP`` are kept.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Body, HTTPException
from fastapi.responses import FileResponse
from pydantic import BaseModel, Field

from api.errors import validation_response
from api.limits import check_job
from api.schemas import ErrorBody, ValidationErrorBody
from api.service import Service, ServiceDep
from api.strict_route import StrictJsonRoute
from services.coordinator.problem import JobInputError
from services.coordinator.spec import CustomTask, JobSpec, TaskSpec
from services.jobs.store import to_json

router = APIRouter(tags=["tasks"], route_class=StrictJsonRoute)  # the strict JSON reader, as POST /jobs

KEEP = 32
_DIGEST = re.compile(r"^[0-9a-f]{16}$")


class ScenePreview(BaseModel):
    url: str = Field(description="the scene's recording (.rrd); open it in a Rerun viewer")
    scene: dict[str, Any] = Field(description="the scene as the planner will see it (defaults filled in)")
    bodies: int


def _previews(service: Service) -> Path:
    return service.settings.data_dir / "previews"


@router.post(
    "/tasks/preview",
    response_model=ScenePreview,
    responses={
        422: {
            "model": ValidationErrorBody,
            "description": "the task or its scene is invalid; each problem names its field",
        }
    },
    summary="check a task and get a recording of its scene",
)
def preview_task(
    task: Annotated[TaskSpec, Body(description="the task object of a job")], service: ServiceDep
) -> Any:
    errors = check_job(JobSpec(task=task), service.settings)
    if errors:  # the submission's own checks, with locations relative to this body
        return validation_response([_relocate(e) for e in errors])
    from services.coordinator.preview import scene_of, write_scene_preview

    try:
        scene = scene_of(task)
    except JobInputError as exc:
        loc = ["body", "custom", "scene"] if isinstance(task, CustomTask) else ["body"]
        return validation_response([{"loc": loc, "msg": str(exc), "type": "value_error"}])
    digest = hashlib.sha256(to_json(scene).encode()).hexdigest()[:16]
    path = _previews(service) / f"{digest}.rrd"
    if not path.is_file():
        write_scene_preview(scene, path, recording_id=f"preview-{digest}")
        _prune(path.parent)
    return ScenePreview(url=f"/tasks/previews/{digest}.rrd", scene=scene, bodies=len(scene.get("bodies", [])))


@router.get(
    "/tasks/previews/{digest}.rrd",
    response_class=FileResponse,
    responses={
        200: {"description": "the scene's recording (.rrd)", "content": {"application/octet-stream": {}}},
        404: {"model": ErrorBody, "description": "no such preview (it may have been pruned: preview again)"},
    },
    summary="a scene preview's recording",
)
def get_preview(digest: str, service: ServiceDep) -> FileResponse:
    path = _previews(service) / f"{digest}.rrd"
    if not _DIGEST.match(digest) or not path.is_file():
        raise HTTPException(404, f"no preview {digest!r}; POST the task to /tasks/preview again")
    return FileResponse(path, media_type="application/octet-stream", filename=f"preview-{digest}.rrd")


def _relocate(error: dict[str, Any]) -> dict[str, Any]:
    """A submission's error location (body.task.custom.scene...) as this body's, which is the task itself
    (body.custom.scene..., as FastAPI names the schema's errors here)."""
    loc = list(error["loc"])
    if loc[:2] == ["body", "task"]:
        loc = ["body", *loc[2:]]
    return {**error, "loc": loc}


def _prune(directory: Path) -> None:
    files = sorted(directory.glob("*.rrd"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in files[KEEP:]:
        old.unlink(missing_ok=True)
