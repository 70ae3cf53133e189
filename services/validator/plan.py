"""The plan file, read by the validator itself from its JSON (``etamp plan --out``'s format, version 1).

Nothing here comes from the planner's models: what the file says is checked for shape and read into plain
dataclasses; a file that is not a plan raises :class:`PlanFormatError` naming the field and what is wrong.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

# action -> parameter names in domains/CONTRACT.md's order (the file stores values by these names)
ACTIONS: dict[str, tuple[str, ...]] = {
    "move_free": ("q1", "q2", "t"),
    "move_holding": ("q1", "q2", "b", "g", "t"),
    "move_base": ("bq1", "bq2", "t"),
    "move_base_holding": ("bq1", "bq2", "b", "g", "t"),
    "pick": ("b", "p", "g", "q", "t"),
    "place": ("b", "p", "g", "q", "t"),
    "clean": ("b", "r"),
    "cook": ("b", "r"),
    "detect-body": ("b", "p", "c"),
}
MOTIONS = ("move_free", "move_holding", "move_base", "move_base_holding")
HOLDING_MOTIONS = ("move_holding", "move_base_holding")
DEFAULT_FLOOR_Z = 0.0  # plan files written before scenes had a floor: the plane the robot stands on


class PlanFormatError(ValueError):
    """Not a readable plan file; the message names the field."""


@dataclass(frozen=True)
class BodyInfo:
    name: str
    shape: str  # "box" | "cylinder"
    size: tuple[float, float, float]  # box: x, y, z; cylinder: diameter, diameter, height
    pose: tuple[float, float, float, float]


@dataclass(frozen=True)
class SurfaceInfo:
    name: str
    size: tuple[float, float, float]
    pose: tuple[float, float, float, float]

    @property
    def top(self) -> float:
        return self.pose[2] + self.size[2] / 2


@dataclass(frozen=True)
class RegionInfo:
    name: str
    surface: str
    center: tuple[float, float]
    size: tuple[float, float]


@dataclass(frozen=True)
class CameraInfo:
    name: str
    position: tuple[float, float, float]
    target: tuple[float, float, float]
    fov_deg: float


@dataclass
class SceneInfo:
    family: str
    bodies: dict[str, BodyInfo]
    surfaces: dict[str, SurfaceInfo]
    regions: dict[str, RegionInfo]
    robot: str
    base: tuple[float, float, float, float]
    camera: CameraInfo | None
    goal: list[list[str]]
    floor_z: float | None  # None: the scene has no floor (a custom scene that turned it off)


@dataclass
class ActionInfo:
    index: int
    name: str
    values: dict[str, Any]
    trajectory: list[list[float]] | None
    grasp_index: int | None

    @property
    def label(self) -> str:
        return f"action {self.index} {self.name}"


@dataclass
class PlanInfo:
    status: str
    reason: str | None
    scene: SceneInfo
    robot_dof: int
    start: list[float] | None
    actions: list[ActionInfo] = field(default_factory=list)


def _numbers(value: Any, n: int | None, where: str) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or (n is not None and len(value) != n):
        raise PlanFormatError(f"{where}: expected {n or 'a list of'} numbers, got {value!r}"[:300])
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise PlanFormatError(f"{where}: expected numbers, got {value!r}"[:300]) from None
    if not all(math.isfinite(v) for v in out):
        raise PlanFormatError(f"{where}: every number must be finite, got {value!r}"[:300])
    return out


def _vec2(value: Any, where: str) -> tuple[float, float]:
    x, y = _numbers(value, 2, where)
    return x, y


def _vec3(value: Any, where: str) -> tuple[float, float, float]:
    x, y, z = _numbers(value, 3, where)
    return x, y, z


def _vec4(value: Any, where: str) -> tuple[float, float, float, float]:
    x, y, z, w = _numbers(value, 4, where)
    return x, y, z, w


def _get(obj: dict[str, Any], key: str, where: str) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        raise PlanFormatError(f"{where}: missing {key!r}")
    return obj[key]


def _positive(size: tuple[float, ...], where: str) -> None:
    if min(size) <= 0:
        raise PlanFormatError(f"{where}: every size must be positive, got {list(size)}")


def read_scene(data: dict[str, Any]) -> SceneInfo:
    where = "scene"
    bodies = {}
    for k, b in enumerate(_get(data, "bodies", where)):
        w = f"scene.bodies[{k}]"
        shape = b.get("shape", "box")
        if shape not in ("box", "cylinder"):
            raise PlanFormatError(f"{w}.shape: {shape!r} is neither 'box' nor 'cylinder'")
        size = _vec3(_get(b, "size", w), f"{w}.size")
        _positive(size, f"{w}.size")
        bodies[str(_get(b, "name", w))] = BodyInfo(
            str(b["name"]), shape, size, _vec4(_get(b, "pose", w), f"{w}.pose")
        )
    surfaces = {}
    for k, s in enumerate(data.get("surfaces") or []):
        w = f"scene.surfaces[{k}]"
        size = _vec3(_get(s, "size", w), f"{w}.size")
        _positive(size, f"{w}.size")
        surfaces[str(_get(s, "name", w))] = SurfaceInfo(
            str(s["name"]), size, _vec4(_get(s, "pose", w), f"{w}.pose")
        )
    regions = {}
    for k, r in enumerate(data.get("regions") or []):
        w = f"scene.regions[{k}]"
        surface = str(_get(r, "surface", w))
        if surface not in surfaces:
            raise PlanFormatError(f"{w}.surface: unknown surface {surface!r}; known: {sorted(surfaces)}")
        regions[str(_get(r, "name", w))] = RegionInfo(
            str(r["name"]),
            surface,
            _vec2(_get(r, "center", w), f"{w}.center"),
            _vec2(_get(r, "size", w), f"{w}.size"),
        )
    robot = data.get("robot") or {}
    kind = str(robot.get("kind", "panda"))
    base = _vec4(robot.get("base", [0.0, 0.0, 0.0, 0.0]), "scene.robot.base")
    cam = data.get("camera")
    camera = None
    if cam is not None:
        camera = CameraInfo(
            str(cam.get("name", "camera")),
            _vec3(_get(cam, "position", "scene.camera"), "scene.camera.position"),
            _vec3(_get(cam, "target", "scene.camera"), "scene.camera.target"),
            float(cam.get("fov_deg", 60.0)),
        )
    floor_z: float | None = DEFAULT_FLOOR_Z
    if "floor" in data:
        floor = data["floor"]
        floor_z = None if floor is None else float(_get(floor, "z", "scene.floor"))
    goal = _get(data, "goal", where)
    if not isinstance(goal, list) or not all(isinstance(a, list) and a for a in goal):
        raise PlanFormatError(
            f"scene.goal: expected a list of atoms like ['On', 'body1', 'region2'], got {goal!r}"
        )
    return SceneInfo(
        str(_get(data, "family", where)),
        bodies,
        surfaces,
        regions,
        kind,
        base,
        camera,
        [[str(x) for x in a] for a in goal],
        floor_z,
    )


def read_plan(data: Any) -> PlanInfo:
    if not isinstance(data, dict):
        raise PlanFormatError(f"a plan file is a JSON object, not {type(data).__name__}")
    status = str(_get(data, "status", "plan file"))
    scene = read_scene(_get(data, "scene", "plan file"))
    dof = int(_get(data, "robot_dof", "plan file"))
    start = data.get("start")
    start_conf = list(_numbers(start, dof, "start")) if start is not None else None
    actions = []
    for i, a in enumerate(data.get("actions") or []):
        w = f"actions[{i}]"
        name = str(_get(a, "name", w))
        if name not in ACTIONS:
            raise PlanFormatError(f"{w}.name: unknown action {name!r}; known: {', '.join(ACTIONS)}")
        values = _get(a, "values", w)
        missing = [k for k in ACTIONS[name] if k not in values]
        if missing:
            raise PlanFormatError(f"{w} ({name}): values lack {missing}; {name} takes {list(ACTIONS[name])}")
        traj = a.get("trajectory")
        trajectory = None
        if traj is not None:
            trajectory = [list(_numbers(q, dof, f"{w}.trajectory[{k}]")) for k, q in enumerate(traj)]
        gi = a.get("grasp_index")
        actions.append(ActionInfo(i, name, dict(values), trajectory, None if gi is None else int(gi)))
    return PlanInfo(status, data.get("reason"), scene, dof, start_conf, actions)
