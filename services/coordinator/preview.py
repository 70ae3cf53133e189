"""A task's scene as a small Rerun recording, to look at before submitting the job (the dashboard's preview).

The scene is built and checked exactly as a job would build it (``problem.prepare``'s first step), so a
scene that previews is one the planner accepts as input, and a scene that does not gets the same reason
the job would fail with.
"""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import Any

from services.coordinator.problem import JobInputError


def scene_of(task: Any) -> dict[str, Any]:
    """The task's scene as JSON, validated (overlaps, floating bodies, reach); JobInputError says why not."""
    from domains import registry
    from domains.scene import SceneError

    try:
        scene = registry.scene_from_task(task)
    except (SceneError, ValueError, KeyError) as exc:
        raise JobInputError(str(exc).strip("'\"")) from exc
    return scene.model_dump(mode="json")


def write_scene_preview(scene: dict[str, Any], path: Path, recording_id: str) -> None:
    """The scene (surfaces, regions, bodies, the robot at its start, the camera) as a complete ``.rrd``."""
    from services.recording import JobRecording

    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.partial")  # two requests never share one
    rec = JobRecording(partial, recording_id)
    rec.world(scene)
    rec.event(
        f"preview of scene {scene.get('name') or scene.get('family')!r}: "
        f"{len(scene.get('bodies', []))} bodies"
    )
    rec.close()
    if rec.errors:
        partial.unlink(missing_ok=True)
        raise RuntimeError(f"the preview recording failed ({rec.errors} errors; see the service log)")
    partial.replace(path)  # readers never see a half-written preview
