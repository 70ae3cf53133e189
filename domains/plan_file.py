"""The plan file: everything needed to replay a plan without the planner (``etamp plan --out``).

``build_plan_file(scene, actions, ...)`` turns a sequence of bound actions (action name + concrete args
in the CONTRACT.md order, optionally the symbolic argument names) into a :class:`PlanFile`; each action's
joint-space trajectory (its ``?t`` argument) is lifted out into ``trajectory``. ``etamp validate`` reads it.
A domain package's plan file is written from plain data by ``domains.plan_json`` (no pydantic on that
path) as the JSON this model reads and dumps unchanged.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from domains.plan_json import ACTION_PARAMS, PLAN_FILE_VERSION, action_text

if TYPE_CHECKING:
    from domains.scene import Scene

__all__ = [
    "ACTION_PARAMS",
    "PLAN_FILE_VERSION",
    "PlanAction",
    "PlanFile",
    "action_text",
    "bind_action",
    "build_plan_file",
]


class PlanAction(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str
    args: list[Any] = Field(
        default_factory=list,
        description="the families: the symbolic arguments (object names); a "
        "domain package: the concrete value of every parameter, in order (JSON)",
    )
    symbols: list[str] | None = Field(
        None, description="a domain package: the symbolic arguments (object names)"
    )
    values: dict[str, Any] = Field(description="concrete value of every parameter, by parameter name")
    trajectory: list[list[float]] | None = Field(
        None, description="joint-space waypoints (robot configurations)"
    )
    grasp_index: int | None = Field(None, description="pick/place: waypoint where the hand grasps/releases")


class PlanFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    version: int = PLAN_FILE_VERSION
    status: Literal["succeeded", "failed", "cancelled"]
    reason: str | None = None
    time_s: float = 0.0
    cost: float = 0.0
    skeleton: dict[str, Any] | None = None
    stats: dict[str, Any] = Field(default_factory=dict)
    scene: dict[str, Any]
    robot_dof: int = Field(
        description="7: arm joints; 10: [x, y, yaw] base + 7 arm joints; 0: a domain package's "
        "plan (no built-in robot)"
    )
    start: list[float] | None = Field(
        None, description="the robot's configuration before the first action (robot_dof values)"
    )
    actions: list[PlanAction] = Field(default_factory=list)

    def bound_actions(self) -> list[tuple[str, list[Any]]]:
        """(action, concrete args in contract order): what DomainModel.apply_action takes."""
        return [(a.name, [a.values[k] for k in ACTION_PARAMS[a.name]]) for a in self.actions]

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.model_dump_json(indent=1))

    @staticmethod
    def load(path: str | Path) -> PlanFile:
        return PlanFile.model_validate(json.loads(Path(path).read_text()))


def bind_action(name: str, values: Sequence[Any], names: Sequence[str] = ()) -> PlanAction:
    if name not in ACTION_PARAMS:
        raise ValueError(f"unknown action {name!r}; known: {', '.join(ACTION_PARAMS)}")
    params = ACTION_PARAMS[name]
    if len(values) != len(params):
        raise ValueError(f"{name} takes {len(params)} arguments {params}, got {len(values)}")
    vals = dict(zip(params, values, strict=True))
    traj = vals.get("t")
    return PlanAction(
        name=name,
        args=list(names),
        values=vals,
        trajectory=[list(map(float, q)) for q in traj["path"]] if isinstance(traj, dict) else None,
        grasp_index=traj.get("grasp_index") if isinstance(traj, dict) else None,
    )


def build_plan_file(
    scene: Scene | dict[str, Any],
    actions: Sequence[tuple[str, Sequence[Any]] | tuple[str, Sequence[Any], Sequence[str]]],
    *,
    status: Literal["succeeded", "failed", "cancelled"] = "succeeded",
    reason: str | None = None,
    time_s: float = 0.0,
    cost: float | None = None,
    skeleton: dict[str, Any] | None = None,
    stats: dict[str, Any] | None = None,
    start: Sequence[float] | None = None,
) -> PlanFile:
    """A plan file from a scene and bound actions ``(name, values[, symbolic names])``.

    ``cost`` defaults to the joint-space length of all trajectories (the motion cost proxy); ``start`` (the
    robot's configuration before the first action) to the family's initial configuration."""
    from domains.scene import Scene, scene_to_json  # the families' scenes: not loaded for a package's plan

    scene_json = scene_to_json(scene) if isinstance(scene, Scene) else dict(scene)
    bound = [bind_action(a[0], a[1], a[2] if len(a) > 2 else ()) for a in actions]
    if cost is None:
        cost = sum(_length(a.trajectory) for a in bound if a.trajectory)
    dof = 10 if scene_json.get("robot", {}).get("kind") == "mobile_panda" else 7
    if start is None:
        from domains.registry import make_model  # the family's model knows where its robot starts
        from domains.scene import SceneError

        try:
            start = make_model(scene_json).initial_state()["robot"]
        except (SceneError, KeyError):
            start = None  # an unreadable scene: the plan file says so in its status, not here
    return PlanFile(
        status=status,
        reason=reason,
        time_s=time_s,
        cost=cost,
        skeleton=skeleton,
        stats=stats or {},
        scene=scene_json,
        robot_dof=dof,
        start=None if start is None else [float(v) for v in start],
        actions=bound,
    )


def _length(path: list[list[float]]) -> float:
    total = 0.0
    for a, b in itertools.pairwise(path):
        total += sum((x - y) ** 2 for x, y in zip(a, b, strict=True)) ** 0.5
    return total
