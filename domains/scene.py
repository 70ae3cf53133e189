"""A scene description as data: what the coordinator, the worker and the API share (JSON, pydantic).

A scene has movable bodies (boxes or cylinders), fixed surfaces (boxes), named regions (areas on top of a
surface where bodies can be supported), the robot and its base pose, a fixed camera, the floor (a plane at
``floor.z``, default 0, that nothing may reach below), the goal and the symbolic object list.
:func:`validate_scene` checks what pydantic cannot: overlapping bodies, floating
bodies, regions out of the robot's reach. Poses are ``[x, y, z, yaw]`` (bodies stand upright).

The pose math is in :mod:`domains.poses`, the grasps in :mod:`domains.grasps`.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, Strict, ValidationError, field_validator

from domains.families import SCENE_FAMILIES
from domains.panda import ROBOT_KINDS
from domains.poses import TOUCH_TOL, aabb, boxes_overlap, footprint

Real = Annotated[float, Strict()]  # a number: not a boolean, not a numeric string (the schema says number)
Vec3 = tuple[Real, Real, Real]
Pose4 = tuple[Real, Real, Real, Real]  # x, y, z, yaw
RGBA = tuple[Real, Real, Real, Real]
PANDA_REACH = 0.85  # metres from the shoulder axis the Panda's grasp frame can reach (top grasps)
FAMILIES = SCENE_FAMILIES  # what a scene's family may say (the table: domains.families)
SceneFamily = Literal[SCENE_FAMILIES]  # type: ignore[valid-type]  # the table's names, as the schema's enum


def positive_size(v: tuple[float, ...]) -> tuple[float, ...]:
    """A body's, surface's or region's extents (metres): each one positive."""
    if min(v) <= 0:
        raise ValueError(f"size {list(v)} must be positive in every dimension")
    return v


Size3 = Annotated[Vec3, AfterValidator(positive_size)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Body(_Model):
    """A movable body standing upright at ``pose`` (its centre)."""

    name: str
    shape: Literal["box", "cylinder"] = "box"
    size: Size3 = Field(description="box: x, y, z extents; cylinder: diameter, diameter, height (metres)")
    pose: Pose4
    color: RGBA = (0.6, 0.6, 0.6, 1.0)
    mass: Real = Field(0.2, gt=0)

    @field_validator("name")
    @classmethod
    def _no_hash(cls, v: str) -> str:
        if not v or "#" in v or " " in v:
            raise ValueError(f"body name {v!r} must be non-empty without '#' or spaces")
        return v


class Surface(_Model):
    """A fixed box (table top, counter, wall, drawer side, shelf board)."""

    name: str
    size: Size3
    pose: Pose4
    color: RGBA = (0.8, 0.7, 0.55, 1.0)


class Region(_Model):
    """A named area on top of ``surface``: bodies supported there have their bottom at the surface top and
    their footprint inside ``size`` (x, y) around ``center`` (x, y, axis-aligned)."""

    name: str
    surface: str
    center: tuple[Real, Real]
    size: Annotated[tuple[Real, Real], AfterValidator(positive_size)]
    color: RGBA = (0.5, 0.5, 0.9, 1.0)


class Robot(_Model):
    kind: str = Field("panda", description=f"one of {', '.join(ROBOT_KINDS)}")
    base: Pose4 = (0.0, 0.0, 0.0, 0.0)

    @field_validator("kind")
    @classmethod
    def _known(cls, v: str) -> str:
        if v not in ROBOT_KINDS:
            raise ValueError(f"unknown robot {v!r}; use one of {', '.join(ROBOT_KINDS)}")
        return v


class Camera(_Model):
    name: str = "camera"
    position: Vec3 = (0.5, 0.0, 1.5)
    target: Vec3 = (0.5, 0.0, 0.0)
    fov_deg: Real = Field(60.0, gt=0, lt=180)


class Floor(_Model):
    """The plane the robot stands on: nothing (robot link, held body) may reach below it."""

    z: Real = Field(0.0, description="height of the floor plane (metres); the robot base may not be below")


class Scene(_Model):
    family: SceneFamily = Field(description=f"one of {', '.join(FAMILIES)}")
    name: str = ""
    bodies: list[Body]
    surfaces: list[Surface] = Field(default_factory=list)
    regions: list[Region] = Field(default_factory=list)
    robot: Robot = Field(default_factory=Robot)
    camera: Camera | None = None
    floor: Floor | None = Field(
        default_factory=Floor,
        description="the floor plane (default: at z = 0); null for a robot that may reach below its base",
    )
    goal: list[list[str]] = Field(description='atoms, e.g. [["On", "body1", "region2"]]')
    objects: list[str] = Field(
        default_factory=list, description="symbolic objects (default: bodies, regions)"
    )

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"no body {name!r}")

    def region(self, name: str) -> Region:
        for r in self.regions:
            if r.name == name:
                return r
        raise KeyError(f"no region {name!r}")

    def surface(self, name: str) -> Surface:
        for s in self.surfaces:
            if s.name == name:
                return s
        raise KeyError(f"no surface {name!r}")

    def region_top(self, name: str) -> float:
        s = self.surface(self.region(name).surface)
        return s.pose[2] + s.size[2] / 2


class SceneError(ValueError):
    """An invalid scene; the message says what is wrong and how to fix it. ``loc`` is where in the scene
    (e.g. ``("bodies", 1, "pose", 0)``; empty when the scene as a whole is wrong)."""

    def __init__(self, message: str, loc: tuple[str | int, ...] = ()) -> None:
        super().__init__(message)
        self.loc = loc


# ---------------------------------------------------------------- validation


def _err(msg: str, *loc: str | int) -> SceneError:
    return SceneError(msg, tuple(loc))


MAX_MAGNITUDE = 1000.0  # metres, radians, kilograms, degrees: anything beyond is a typo or an overflow
PDDL_NAME = re.compile(r"^[a-z][a-z0-9_-]*$")  # body and region names become PDDL objects as they are


def _check_numbers(value: Any, loc: tuple[str | int, ...]) -> None:
    """Every number finite and within +-MAX_MAGNITUDE (a JSON reader may let NaN, Infinity or 1e308 in)."""
    if isinstance(value, float | int) and not isinstance(value, bool):
        if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE:
            where = ".".join(str(p) for p in loc)
            raise _err(
                f"{where} = {value!r} is out of range: every coordinate, size, angle and mass must be a "
                f"finite number within +-{MAX_MAGNITUDE:g}",
                *loc,
            )
    elif isinstance(value, dict):
        for k, v in value.items():
            _check_numbers(v, (*loc, k))
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            _check_numbers(v, (*loc, i))


def parse_scene(data: dict[str, Any] | str) -> Scene:
    """Parse and validate a scene (dict or JSON text); raises SceneError with a readable message."""
    try:
        scene = Scene.model_validate_json(data) if isinstance(data, str) else Scene.model_validate(data)
    except ValidationError as exc:
        parts = []
        for e in exc.errors():
            loc = ".".join(str(x) for x in e["loc"])
            parts.append(f"{loc}: {e['msg']}")
        raise _err("invalid scene: " + "; ".join(parts)) from None
    validate_scene(scene)
    return scene


def validate_scene(scene: Scene) -> None:
    """Geometric sanity checks; raises SceneError naming the offending objects and the fix."""
    _check_numbers(scene.model_dump(include={"bodies", "surfaces", "regions", "robot", "camera"}), ())
    if not scene.bodies:
        raise _err("the scene has no bodies: add at least one movable body", "bodies")
    seen: dict[str, str] = {}
    for kind, items in (("bodies", scene.bodies), ("surfaces", scene.surfaces), ("regions", scene.regions)):
        for i, item in enumerate(items):
            if item.name in seen:
                raise _err(
                    f"duplicate name {item.name!r} (also in {seen[item.name]}): every body, surface and "
                    "region needs its own name",
                    kind,
                    i,
                    "name",
                )
            seen[item.name] = kind
            if kind != "surfaces" and not PDDL_NAME.match(item.name):
                raise _err(
                    f"{kind[:-1] if kind == 'regions' else 'body'} name {item.name!r} is not a valid "
                    "object name: use lower-case letters, digits, '_' and '-', starting with a letter",
                    kind,
                    i,
                    "name",
                )
    surfaces = {s.name: s for s in scene.surfaces}
    for i, r in enumerate(scene.regions):
        if r.surface not in surfaces:
            raise _err(
                f"region {r.name!r} lies on unknown surface {r.surface!r}; known: {sorted(surfaces)}",
                "regions",
                i,
                "surface",
            )
    if not scene.goal:
        raise _err('the goal is empty: give at least one atom, e.g. [["On", "body1", "region2"]]', "goal")
    known = set(seen) | {"camera"}
    for i, atom in enumerate(scene.goal):
        if not atom:
            raise _err("an empty goal atom: write atoms like ['On', 'body1', 'region2']", "goal", i)
        for j, arg in enumerate(atom[1:], start=1):
            if arg not in known:
                raise _err(f"goal atom {atom} names unknown object {arg!r}", "goal", i, j)
    solids = [(b.name, b.size, b.pose) for b in scene.bodies]
    fixed_solids = [(f.name, f.size, f.pose) for f in scene.surfaces]
    for i, (na, sa, pa) in enumerate(solids):
        for nb, sb, pb in solids[i + 1 :] + fixed_solids:
            if boxes_overlap(sa, pa, sb, pb):
                raise _err(f"bodies {na!r} and {nb!r} overlap: move one of them apart", "bodies", i, "pose")
    if scene.floor is not None:
        if scene.robot.base[2] < scene.floor.z - TOUCH_TOL:
            raise _err(
                f"the robot base (z={scene.robot.base[2]:.3f}) is below the floor (z={scene.floor.z:.3f}): "
                "raise the base or lower floor.z",
                "robot",
                "base",
            )
        for index, b in enumerate(scene.bodies):
            if b.pose[2] - b.size[2] / 2 < scene.floor.z - TOUCH_TOL:
                raise _err(
                    f"body {b.name!r} reaches below the floor (z={scene.floor.z:.3f}): "
                    "raise it onto a surface",
                    "bodies",
                    index,
                    "pose",
                )
    fixed = [(f.name, aabb(f.size, f.pose)) for f in scene.surfaces]
    for index, b in enumerate(scene.bodies):
        bottom = b.pose[2] - b.size[2] / 2
        supported = False
        for _, (slo, shi) in fixed:
            inside = (
                slo[0] - TOUCH_TOL <= b.pose[0] <= shi[0] + TOUCH_TOL
                and slo[1] - TOUCH_TOL <= b.pose[1] <= shi[1] + TOUCH_TOL
            )
            if inside and abs(bottom - shi[2]) <= TOUCH_TOL:
                supported = True
        if not supported:
            raise _err(
                f"body {b.name!r} floats: its bottom (z={bottom:.3f}) rests on no surface below its centre; "
                "set its z to a surface top plus half its height",
                "bodies",
                index,
                "pose",
            )
    if scene.robot.kind == "panda":
        bx, by, bz, _ = scene.robot.base
        for ri, r in enumerate(scene.regions):
            top = scene.region_top(r.name)
            # nearest point of the region to the shoulder (0.333 m above the base)
            dx = max(abs(r.center[0] - bx) - r.size[0] / 2, 0.0)
            dy = max(abs(r.center[1] - by) - r.size[1] / 2, 0.0)
            d = math.sqrt(dx * dx + dy * dy + (top + 0.1 - (bz + 0.333)) ** 2)
            if d > PANDA_REACH:
                raise _err(
                    f"region {r.name!r} is out of reach: its nearest point is {d:.2f} m from the Panda's "
                    f"shoulder (reach {PANDA_REACH} m); "
                    f"move it closer to the robot base at ({bx:.2f}, {by:.2f})",
                    "regions",
                    ri,
                    "center",
                )


def scene_json_schema() -> dict[str, Any]:
    return Scene.model_json_schema()


def scene_to_json(scene: Scene) -> dict[str, Any]:
    return json.loads(scene.model_dump_json())


def supported_in(scene: Scene, body: str, pose: Sequence[float], region: str, tol: float = 5e-3) -> bool:
    """Whether ``body`` at ``pose`` rests on ``region``: bottom at the surface top, footprint inside."""
    b = scene.body(body)
    r = scene.region(region)
    hx, hy = footprint(b.size, pose[3])
    if abs(pose[2] - b.size[2] / 2 - scene.region_top(region)) > tol:
        return False
    return (
        abs(pose[0] - r.center[0]) <= r.size[0] / 2 - hx + tol
        and abs(pose[1] - r.center[1]) <= r.size[1] / 2 - hy + tol
    )


if __name__ == "__main__":  # python -m domains.scene > scene.schema.json
    print(json.dumps(scene_json_schema(), indent=1))
