"""Checks of a job request beyond its lax schema, run at submission so a job that cannot run is a 422 that
names the field and the value sent, never a job that fails after waiting its turn.

1. The strict schema: ``JobSpec`` validated in pydantic's strict mode (no ``"20"`` for 20, no ``true`` for
   1); the body itself was read by :mod:`services.strict_json` (no NaN, no Infinity).
2. A custom scene: its size, then ``domains.scene.Scene`` in strict mode, then the coordinator's own
   preparation of the task (``services.coordinator.problem.prepare``: ``validate_scene``, the PDDL of the
   goal, the domain model), exactly what the job would run at its start.
"""

from __future__ import annotations

import importlib
import json
import re
from typing import Any

from pydantic import BaseModel, ValidationError

from api.settings import Settings
from services.coordinator.spec import CustomTask, JobSpec, PackageTask
from services.strict_json import describe

SCENE_LOC: tuple[str, ...] = ("body", "task", "custom", "scene")
_PDDL_PREFIX = re.compile(r"^\S+\.pddl:\d+: ")  # the generated problem file a user never wrote
_PREDICATE = re.compile(r"predicate '([^']+)'|the goal: (\S+) expects")


def scene_model() -> type[BaseModel] | None:
    """``domains.scene.Scene`` if that module exists (built by the worlds' owner), else None."""
    try:
        module = importlib.import_module("domains.scene")
    except ImportError:
        return None
    model = getattr(module, "Scene", None)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def pydantic_errors(exc: ValidationError, prefix: tuple[Any, ...]) -> list[dict[str, Any]]:
    """Pydantic's errors with ``prefix`` before each loc and the value sent at the end of each message."""
    out = []
    for e in exc.errors():
        msg = e["msg"]
        if e["type"] not in ("missing", "union_tag_not_found") and "input" in e:
            msg = f"{msg}, got {describe(e['input'])}"
        out.append(_error((*prefix, *e["loc"]), msg, e["type"]))
    return out


def strict_spec(raw: Any) -> tuple[JobSpec | None, list[dict[str, Any]]]:
    """The job validated strictly: the same model as the lax one FastAPI ran, without its coercions."""
    try:
        return JobSpec.model_validate(raw, strict=True), []
    except ValidationError as exc:
        return None, pydantic_errors(exc, ("body",))


def check_job(spec: JobSpec, settings: Settings) -> list[dict[str, Any]]:
    """Problems as FastAPI validation errors (loc, msg, type); empty when the job is acceptable."""
    if isinstance(spec.task, PackageTask):
        return package_errors(spec.task, settings)
    if not isinstance(spec.task, CustomTask):
        return []
    scene = spec.task.scene
    text = json.dumps(scene, separators=(",", ":"))
    size = len(text.encode())
    if size > settings.max_scene_bytes:
        return [_error(SCENE_LOC, f"the scene is {size} bytes of JSON; the limit is {settings.max_scene_bytes}",
                       "too_long")]
    bodies = scene.get("bodies")
    if isinstance(bodies, list | dict) and len(bodies) > settings.max_scene_bodies:
        return [_error((*SCENE_LOC, "bodies"),
                       f"the scene has {len(bodies)} bodies; at most {settings.max_scene_bodies} are allowed",
                       "too_long")]
    model = scene_model()
    if model is None:
        return []
    try:
        model.model_validate_json(text, strict=True)  # JSON mode: arrays for tuples, nothing coerced
    except ValidationError as exc:
        return pydantic_errors(exc, SCENE_LOC)
    except (ValueError, TypeError) as exc:  # a model validator that raised outside pydantic's wrapper
        return [_error(SCENE_LOC, str(exc), "value_error")]
    return _prepare_errors(spec.task)


def _prepare_errors(task: CustomTask) -> list[dict[str, Any]]:
    """What the coordinator's own start of the job would reject, located in the scene where possible."""
    from services.coordinator.problem import JobInputError, prepare

    try:
        prepare(task)
    except JobInputError as exc:
        msg = _PDDL_PREFIX.sub("", str(exc))
        loc = tuple(getattr(exc.__cause__, "loc", ()) or ())
        if not loc and "goal" in msg:
            loc = _goal_loc(task.scene, msg)
        return [_error((*SCENE_LOC, *loc), msg, "scene_invalid")]
    return []


PACKAGE_LOC: tuple[str, ...] = ("body", "task", "package")


def package_errors(task: PackageTask, settings: Settings) -> list[dict[str, Any]]:
    """A package task: the package on the allow-list, its problem parsed against its domain, the values
    naming objects of the problem, every stream implemented (the coordinator's own preparation)."""
    from services.coordinator.problem import JobInputError, prepare

    allowed = settings.allowed_packages
    if task.package not in allowed:
        hint = f"allowed here: {', '.join(allowed)}" if allowed else "this service allows none (etamp serve --package M)"
        return [_error((*PACKAGE_LOC, "package"), f"domain package {task.package!r} is not served here; {hint}",
                       "package_not_allowed")]
    try:
        prepare(task)
    except JobInputError as exc:
        msg = str(exc)
        field = "values" if msg.startswith("values ") else "problem" if "problem.pddl:" in msg else "package"
        return [_error((*PACKAGE_LOC, field), msg, "package_invalid")]
    return []


def _goal_loc(scene: dict[str, Any], msg: str) -> tuple[Any, ...]:
    """goal.<i>.0 for the atom whose predicate the message names, else goal."""
    match = _PREDICATE.search(msg)
    name = (match.group(1) or match.group(2)).lower() if match else None
    for i, atom in enumerate(scene.get("goal") or []):
        if name and isinstance(atom, list) and atom and str(atom[0]).lower() == name:
            return ("goal", i, 0)
    return ("goal",)


def warm_up() -> None:
    """Import what the first custom-scene check needs (the planner's PDDL parser, the domain models), so
    that check is as fast as every later one."""
    from domains.registry import make_scene
    from domains.scene import scene_to_json

    scene = scene_to_json(make_scene("transport", bodies=1, seed=0))
    _prepare_errors(CustomTask(scene={**scene, "family": "custom"}))


def _error(loc: tuple[Any, ...], msg: str, kind: str) -> dict[str, Any]:
    return {"loc": list(loc), "msg": msg, "type": kind}
