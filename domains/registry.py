"""Family name -> scene generator, DomainModel class and parameter schema.

``make_scene(family, **params)`` builds a seeded instance; ``make_model(scene)`` the family's pure-Python
DomainModel; ``scene_from_task(task)`` turns a job spec's task (TransportTask, CookTask, RegraspTask,
CustomTask as dicts or models) into a validated scene.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from domains.scene import Scene, SceneError, parse_scene


class FamilyParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    bodies: int = Field(1, ge=1, le=8)
    seed: int = Field(0, ge=0, le=2**31 - 1)


@dataclass(frozen=True)
class Family:
    name: str
    generator: str  # "module:function(bodies, seed) -> Scene"
    model: str  # "module:Class(scene)"
    max_bodies: int
    description: str


FAMILIES: dict[str, Family] = {
    "transport": Family(
        "transport",
        "domains.transport.scene:generate",
        "domains.transport.model:TransportModel",
        6,
        "move the short green body1 from region1 to region2; taller bodies block the way",
    ),
    "cook": Family(
        "cook",
        "domains.cook.scene:generate",
        "domains.cook.model:CookModel",
        8,
        "clean every body on the sink, then cook it on the tight stove; the base must move",
    ),
    "regrasp": Family(
        "regrasp",
        "domains.regrasp.scene:generate",
        "domains.regrasp.model:RegraspModel",
        1,
        "take the cuboid out of the drawer (top grasp) and stand it on the shelf (side grasp)",
    ),
}
# a custom scene picks its semantics by the robot and the goal: cook-like if mobile, else transport-like
CUSTOM_MODEL = {
    "panda": "domains.transport.model:TransportModel",
    "mobile_panda": "domains.cook.model:CookModel",
}


def _load(spec: str) -> Any:
    module, attr = spec.split(":")
    return getattr(importlib.import_module(module), attr)


def make_scene(family: str, bodies: int = 1, seed: int = 0) -> Scene:
    if family not in FAMILIES:
        raise SceneError(f"unknown family {family!r}; known: {', '.join(FAMILIES)} (or send a custom scene)")
    fam = FAMILIES[family]
    if not 1 <= bodies <= fam.max_bodies:
        raise SceneError(f"{family} takes 1-{fam.max_bodies} bodies, not {bodies}")
    if family == "regrasp":
        return _load(fam.generator)(seed=seed)
    return _load(fam.generator)(bodies=bodies, seed=seed)


def make_model(scene: Scene | dict[str, Any]) -> Any:
    scene = scene if isinstance(scene, Scene) else parse_scene(scene)
    spec = FAMILIES[scene.family].model if scene.family in FAMILIES else CUSTOM_MODEL[scene.robot.kind]
    return _load(spec)(scene)


def scene_from_task(task: Any) -> Scene:
    data = task.model_dump() if isinstance(task, BaseModel) else dict(task)
    family = data.get("family")
    if family == "custom":
        scene = dict(data["scene"])
        scene.setdefault("family", "custom")
        return parse_scene(scene)
    return make_scene(family, bodies=int(data.get("bodies", 1)), seed=int(data.get("seed", 0)))
