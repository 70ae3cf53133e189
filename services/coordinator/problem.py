"""From a job's task to what the planner needs: the scene, its symbolic task and its domain model."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from domains import registry
from domains.scene import Scene, SceneError
from domains.symbolic import FAMILIES, symbolic_task

# A custom scene plans with the PDDL of the family whose robot it uses.
CUSTOM_PDDL = {"panda": "transport", "mobile_panda": "cook"}


class JobInputError(ValueError):
    """The job cannot run as asked (invalid scene, unknown family): a reason a person can act on."""


@dataclass
class PreparedJob:
    scene: Scene
    scene_dict: dict[str, Any]
    symbolic: Any  # services.planner.skeletons.SymbolicTask
    model: Any  # a DomainModel


def prepare(task: Any) -> PreparedJob:
    """Build and validate the scene of ``task`` (a TaskSpec), its symbolic task and its domain model."""
    try:
        scene = registry.scene_from_task(task)
        symbolic = symbolic_task_for_scene(scene)
        model = registry.make_model(scene)
    except (SceneError, ValueError, KeyError) as exc:
        raise JobInputError(str(exc).strip("'\"")) from exc
    return PreparedJob(scene, scene.model_dump(mode="json"), symbolic, model)


def symbolic_task_for_scene(scene: Scene) -> Any:
    if scene.family in FAMILIES:
        return symbolic_task(scene.family, [b.name for b in scene.bodies])
    return _custom_symbolic_task(scene)


def _custom_symbolic_task(scene: Scene) -> Any:
    """A user's scene: its bodies, regions, supports and goal over the PDDL of its robot's family."""
    family = CUSTOM_PDDL.get(scene.robot.kind)
    if family is None:
        raise JobInputError(f"no PDDL domain for robot {scene.robot.kind!r}; use one of {', '.join(CUSTOM_PDDL)}")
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
