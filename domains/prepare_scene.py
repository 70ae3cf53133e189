"""``prepare`` of the built-in families and of custom scenes (their rows of ``domains.families.DOMAINS``):
the scene built and validated, its symbolic task over its family's PDDL, its family's state model."""

from __future__ import annotations

from typing import Any

from domains import registry
from domains.families import CUSTOM, scene_family
from domains.prepare import JobInputError, ScenePreparedJob, optimistic_values
from domains.scene import Scene, SceneError
from domains.symbolic import symbolic_task


def prepare_scene(
    task: dict[str, Any], optimistic: dict[str, float] | None = None, *, problem_file: str | None = None
) -> ScenePreparedJob:
    """A scene task (``problem_file`` is a package problem's: a scene has none)."""
    try:
        scene = registry.scene_from_task(task)
        symbolic = symbolic_task_for_scene(scene)
        model = registry.make_model(scene)
    except (SceneError, ValueError, KeyError) as exc:
        raise JobInputError(str(exc).strip("'\"")) from exc
    symbolic.costs.optimistic.update(optimistic_values(symbolic, optimistic or {}))
    return ScenePreparedJob(scene, scene.model_dump(mode="json"), symbolic, model)


def symbolic_task_for_scene(scene: Scene) -> Any:
    """The scene's task over its family's PDDL: a built-in family's generated problem, or (a custom scene)
    its bodies, regions, supports and goal over the PDDL of its robot's family."""
    try:
        family = scene_family(scene.family, scene.robot.kind).name
    except KeyError as exc:
        raise JobInputError(str(exc).strip("'\"")) from None
    if scene.family != CUSTOM:
        return symbolic_task(family, [b.name for b in scene.bodies])
    return symbolic_task(
        family,
        [b.name for b in scene.bodies],
        name=scene.name or "custom",
        regions=[r.name for r in scene.regions],
        supports={b.name: _support_region(scene, b) for b in scene.bodies},
        goal=scene.goal,
    )


def _support_region(scene: Scene, body: Any) -> str | None:
    """The region whose area contains the body's centre and whose surface its bottom rests on."""
    for r in scene.regions:
        inside = all(abs(body.pose[i] - r.center[i]) <= r.size[i] / 2 for i in range(2))
        if inside and abs(body.pose[2] - body.size[2] / 2 - scene.region_top(r.name)) < 5e-3:
            return r.name
    return None
