"""Scenes and state models of the families (the table is ``domains.families``).

``make_scene(family, **params)`` builds a seeded instance; ``make_model(scene)`` the family's pure-Python
DomainModel; ``scene_from_task(task)`` turns a job spec's task (TransportTask, CookTask, RegraspTask,
CustomTask as dicts or models) into a validated scene.
"""

from __future__ import annotations

import importlib
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from domains.families import FAMILIES, scene_family
from domains.scene import Scene, SceneError, parse_scene


class FamilyParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    bodies: int = Field(1, ge=1, le=max(f.max_bodies for f in FAMILIES.values()))
    seed: int = Field(0, ge=0, le=2**31 - 1)


def _load(spec: str) -> Any:
    module, attr = spec.split(":")
    return getattr(importlib.import_module(module), attr)


def make_scene(family: str, bodies: int = 1, seed: int = 0) -> Scene:
    if family not in FAMILIES:
        raise SceneError(f"unknown family {family!r}; known: {', '.join(FAMILIES)} (or send a custom scene)")
    fam = FAMILIES[family]
    if not fam.min_bodies <= bodies <= fam.max_bodies:
        raise SceneError(f"{family} takes {fam.min_bodies}-{fam.max_bodies} bodies, not {bodies}")
    if fam.fixed_bodies:
        return _load(fam.generator)(seed=seed)
    return _load(fam.generator)(bodies=bodies, seed=seed)


def make_model(scene: Scene | dict[str, Any]) -> Any:
    """The state model of a scene: its family package's ``model`` hook (a custom scene:
    its robot's family)."""
    scene = scene if isinstance(scene, Scene) else parse_scene(scene)
    package = scene_family(scene.family, scene.robot.kind).package
    return importlib.import_module(package).state_model({"scene": scene})


def scene_from_task(task: Any) -> Scene:
    data = task.model_dump() if isinstance(task, BaseModel) else dict(task)
    family = data.get("family")
    if family == "custom":
        scene = dict(data["scene"])
        scene.setdefault("family", "custom")
        return parse_scene(scene)
    fam = FAMILIES.get(str(family))
    default = fam.default_bodies if fam is not None else 1
    return make_scene(family, bodies=int(data.get("bodies", default)), seed=int(data.get("seed", 0)))
