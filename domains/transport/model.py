"""Concrete semantics of the pick-and-place families, pure Python (no pybullet): fast enough for every
tree node.

State: ``{"bodies": {name: [x, y, z, yaw]}, "robot": [conf], "held": null | {"body", "grasp"}}``.
Values: pose ``[x, y, z, yaw]``; grasp ``{"name", "tf": [x, y, z, qx, qy, qz, qw]}`` (grasp frame in the body
frame); configuration: list of joint values; trajectory ``{"path": [[conf], ...], "grasp_index"?: i}``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

from domains.grasps import grasp
from domains.panda import start_conf
from domains.scene import Scene, parse_scene
from services.planner.domain_model import DecisionKind

YAW_WEIGHT = 0.1  # metres per radian in the pose distance


def _copy_state(state: dict[str, Any]) -> dict[str, Any]:
    return {
        "bodies": {k: list(v) for k, v in state["bodies"].items()},
        "robot": list(state["robot"]),
        "held": None
        if state.get("held") is None
        else {"body": state["held"]["body"], "grasp": state["held"]["grasp"]},
    }


class PickPlaceModel:
    """DomainModel for a fixed-base Panda picking and placing upright bodies (transport)."""

    DECISIONS: ClassVar[dict[str, DecisionKind]] = {"sample-pose": "continuous", "sample-grasp": "discrete"}

    def __init__(self, scene: Scene | dict[str, Any]):
        self.scene = scene if isinstance(scene, Scene) else parse_scene(scene)
        self._sizes = {b.name: b.size for b in self.scene.bodies}

    def q0(self) -> list[float]:
        return start_conf("panda", self.scene.robot.base)

    def initial_state(self) -> dict[str, Any]:
        return {"bodies": {b.name: list(b.pose) for b in self.scene.bodies}, "robot": self.q0(), "held": None}

    def initial_values(self) -> dict[str, Any]:
        values: dict[str, Any] = {f"p_{b.name}": list(b.pose) for b in self.scene.bodies}
        values["q0"] = self.q0()
        return values

    def decision_kind(self, stream: str) -> DecisionKind | None:
        return self.DECISIONS.get(stream)

    def world_key(self, state: Any) -> str:
        """What a stream result depends on besides its inputs: where the bodies are (not the robot's
        configuration or what it holds: IK and motion results are checked in both hand modes)."""
        return repr(sorted((name, tuple(pose)) for name, pose in state["bodies"].items()))

    def grasps(self, body: str) -> list[dict[str, Any]]:
        size = self._sizes[body]
        return [grasp(size, "top", 0), grasp(size, "top", 1)]

    def discrete_choices(self, stream: str, inputs: Sequence[Any], state: Any) -> Sequence[Any]:
        if self.decision_kind(stream) != "discrete":
            raise ValueError(f"{stream} is not a discrete decision stream")
        return [[g] for g in self.grasps(inputs[0])]

    def distance(self, stream: str, a: Sequence[Any], b: Sequence[Any]) -> float:
        pa, pb = a[0], b[0]
        dyaw = abs((pa[3] - pb[3] + math.pi) % (2 * math.pi) - math.pi)
        return math.dist(pa[:3], pb[:3]) + YAW_WEIGHT * dyaw

    def apply_action(self, state: Any, action: str, args: Sequence[Any]) -> Any:
        new = _copy_state(state)
        if action in ("move_free", "move_holding", "move_base", "move_base_holding"):
            new["robot"] = list(args[-1]["path"][-1])
        elif action == "pick":
            body, pose, g, _q, t = args
            new["bodies"][body] = list(pose)
            new["held"] = {"body": body, "grasp": g}
            new["robot"] = list(t["path"][-1])
        elif action == "place":
            body, pose, _g, _q, t = args
            new["bodies"][body] = list(pose)
            new["held"] = None
            new["robot"] = list(t["path"][-1])
        elif action in ("clean", "cook", "detect-body"):
            pass  # symbolic only: no geometry changes
        else:
            raise ValueError(f"unknown action {action!r}")
        return new


TransportModel = PickPlaceModel
