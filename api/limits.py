"""Checks of a job request beyond its schema, run at submission so a job that cannot run is a 422 that names
the field, never a job that fails after waiting its turn.

The schema (``services.coordinator.spec.JobSpec``, custom scenes typed as ``domains.scene.Scene``, strict
numbers) was checked by FastAPI already, on a body read by :mod:`services.strict_json` (no NaN, no
Infinity). Here come what depends on this service's settings and what only the coordinator knows:

1. A custom scene: its size and number of bodies (the service's limits), then the coordinator's own
   preparation of the task (``services.coordinator.problem.prepare``: ``validate_scene``, the PDDL of the
   goal, the domain model), exactly what the job would run at its start.
2. A domain package's task: the package on the allow-list, its problem parsed, its values, its streams.
3. ``optimistic_values``: each a function the task declares.
"""

from __future__ import annotations

import re
from typing import Any

from api.settings import Settings
from services.coordinator.spec import CustomTask, JobSpec, PackageTask

SCENE_LOC: tuple[str, ...] = ("body", "task", "custom", "scene")
_PDDL_PREFIX = re.compile(r"^\S+\.pddl:\d+: ")  # the generated problem file a user never wrote
_PREDICATE = re.compile(r"predicate '([^']+)'|the goal: (\S+) expects")


def check_job(spec: JobSpec, settings: Settings) -> list[dict[str, Any]]:
    """Problems as FastAPI validation errors (loc, msg, type); empty when the job is acceptable."""
    if isinstance(spec.task, PackageTask):
        return package_errors(spec.task, settings, spec.optimistic_values)
    if spec.optimistic_values:
        errors = optimistic_errors(spec)
        if errors:
            return errors
    if not isinstance(spec.task, CustomTask):
        return []
    scene = spec.task.scene
    size = len(scene.model_dump_json().encode())
    if size > settings.max_scene_bytes:
        return [
            _error(
                SCENE_LOC,
                f"the scene is {size} bytes of JSON; the limit is {settings.max_scene_bytes}",
                "too_long",
            )
        ]
    if len(scene.bodies) > settings.max_scene_bodies:
        return [
            _error(
                (*SCENE_LOC, "bodies"),
                f"the scene has {len(scene.bodies)} bodies; at most {settings.max_scene_bodies} are allowed",
                "too_long",
            )
        ]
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
            loc = _goal_loc(task.scene.goal, msg)
        return [_error((*SCENE_LOC, *loc), msg, "scene_invalid")]
    return []


PACKAGE_LOC: tuple[str, ...] = ("body", "task", "package")


def package_errors(
    task: PackageTask, settings: Settings, optimistic: dict[str, float] | None = None
) -> list[dict[str, Any]]:
    """A package task: the package on the allow-list, its problem parsed against its domain, the values
    naming objects of the problem, every stream implemented (the coordinator's own preparation)."""
    from services.coordinator.problem import JobInputError, prepare

    allowed = settings.allowed_packages
    if task.package not in allowed:
        hint = (
            f"allowed here: {', '.join(allowed)}"
            if allowed
            else "this service allows none (etamp serve --package M)"
        )
        return [
            _error(
                (*PACKAGE_LOC, "package"),
                f"domain package {task.package!r} is not served here; {hint}",
                "package_not_allowed",
            )
        ]
    # the cheap size check first: a parse is linear, planning is not (a problem_name's problem is the
    # installed package's own)
    objects = problem_objects(task.problem) if task.problem is not None else None
    if objects is not None and objects > settings.max_problem_objects:
        return [
            _error(
                (*PACKAGE_LOC, "problem"),
                f"the problem declares {objects} objects; this service allows at most "
                f"{settings.max_problem_objects} (ETAMP_MAX_PROBLEM_OBJECTS)",
                "too_long",
            )
        ]
    try:
        prepare(task, optimistic)
    except JobInputError as exc:
        by_object = getattr(exc.__cause__, "problems", None)  # domains.package_values: one per object
        if isinstance(by_object, dict):
            keys = {str(k).lower(): str(k) for k in task.values}  # the names as the user wrote them
            return [
                _error((*PACKAGE_LOC, "values", keys.get(obj, obj)), msg, "value_type")
                for obj, msg in by_object.items()
            ]
        msg = str(exc)
        if msg.startswith(OPTIMISTIC_PREFIX):
            return [_error(OPTIMISTIC_LOC, msg, "optimistic_value_invalid")]
        field = "values" if msg.startswith("values ") else "problem" if "problem.pddl:" in msg else "package"
        if task.problem_name is not None and field != "values":
            field = "problem_name" if "PROBLEMS" in msg else field
        return [_error((*PACKAGE_LOC, field), msg, "package_invalid")]
    return []


OPTIMISTIC_LOC: tuple[str, ...] = ("body", "optimistic_values")
OPTIMISTIC_PREFIX = "optimistic value "  # services.coordinator.problem.optimistic_values's messages


def optimistic_errors(spec: JobSpec) -> list[dict[str, Any]]:
    """``optimistic_values`` of a family's or a custom scene's task: functions its PDDL declares."""
    from domains.families import CUSTOM_FAMILY_OF_ROBOT
    from domains.symbolic import symbolic_task
    from services.coordinator.problem import JobInputError, optimistic_values

    task = spec.task
    family = (
        CUSTOM_FAMILY_OF_ROBOT.get(task.scene.robot.kind) if isinstance(task, CustomTask) else task.family
    )
    try:
        optimistic_values(symbolic_task(str(family)), spec.optimistic_values)
    except (JobInputError, KeyError) as exc:
        return [_error(OPTIMISTIC_LOC, str(exc).strip("'\""), "optimistic_value_invalid")]
    return []


def problem_objects(text: str) -> int | None:
    """How many objects a PDDL problem's ``(:objects ...)`` declares, from its s-expressions alone (no
    model, no grounding); None when it does not parse (the full check then says where)."""
    from services.planner.pddl.sexpr import PddlSyntaxError, SList, parse_sexprs

    try:
        exprs = parse_sexprs(text)
    except PddlSyntaxError:
        return None
    for top in exprs:
        if not isinstance(top, SList):
            continue
        for section in top[2:]:
            if isinstance(section, SList) and section and section[0] == ":objects":
                items = section[1:]
                types = sum(1 for item in items if item == "-")  # '- type' names no object
                return len(items) - 2 * types
    return 0


def _goal_loc(goal: list[list[str]], msg: str) -> tuple[Any, ...]:
    """goal.<i>.0 for the atom whose predicate the message names, else goal."""
    match = _PREDICATE.search(msg)
    name = (match.group(1) or match.group(2)).lower() if match else None
    for i, atom in enumerate(goal):
        if name and atom and atom[0].lower() == name:
            return ("goal", i, 0)
    return ("goal",)


def warm_up() -> None:
    """Import what the first custom-scene check needs (the planner's PDDL parser, the domain models), so
    that check is as fast as every later one."""
    from domains.registry import make_scene
    from domains.scene import scene_to_json

    scene = scene_to_json(make_scene("transport", bodies=1, seed=0))
    _prepare_errors(CustomTask.model_validate({"family": "custom", "scene": {**scene, "family": "custom"}}))


def _error(loc: tuple[Any, ...], msg: str, kind: str) -> dict[str, Any]:
    return {"loc": list(loc), "msg": msg, "type": kind}
