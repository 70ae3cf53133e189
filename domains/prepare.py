"""From a job's task to what the planner needs, asked of the task's domain once per job.

Each row of the one table (``domains.families.DOMAINS``) names its domain's ``prepare(task, optimistic,
problem_file=None)``: the built-in families and custom scenes ``domains.prepare_scene``, a domain package's
problem ``domains.prepare_package``. What it returns, a :class:`PreparedJob`, is what the rest of the job
asks instead of testing the task's family: the symbolic task, the state model, what the workers get, the
domain package they must serve, the plan file a plan becomes and what the recording shows of it.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from domains.families import DOMAINS

if TYPE_CHECKING:
    from domains.plan_file import PlanFile
    from domains.scene import Scene
    from services.planner.skeletons import SymbolicTask

Actions = Sequence[tuple[str, Sequence[Any], Sequence[str]]]  # (name, concrete values, symbolic names)


class JobInputError(ValueError):
    """The job cannot run as asked (invalid scene, unknown family): a reason a person can act on."""


@dataclass
class PreparedJob:
    """A prepared task; :class:`ScenePreparedJob` or :class:`PackagePreparedJob` say what differs."""

    scene: Scene | None  # None for a domain package's problem (no built-in scene)
    scene_dict: dict[str, Any]  # what the workers get: a built-in scene, or {"family": "package", ...}
    symbolic: SymbolicTask
    model: Any  # a DomainModel
    package: Any = None  # domains.package.DomainPackage of a package task
    # the evaluation world preparing built here (a package's PackageWorld, for its eager tests, discrete
    # choices or STREAMS(world)), which the model's discrete choices keep using; None when it built none
    world: Any = None

    @property
    def worker_packages(self) -> tuple[str, ...]:
        """The domain packages the job's workers must serve."""
        return ()

    def start_recording(self, recorder: Any) -> None:
        """What the recording shows before the search starts."""

    def plan_file(self, actions: Actions, **fields: Any) -> PlanFile:
        """The plan file of the search's plan (``fields``: time_s, cost, skeleton, stats)."""
        raise NotImplementedError

    def plan_json(self, actions: Actions, **fields: Any) -> dict[str, Any]:
        """:meth:`plan_file` as JSON data (what ``etamp plan --out`` writes)."""
        return self.plan_file(actions, **fields).model_dump(mode="json")

    def record_plan(self, recorder: Any, plan: dict[str, Any]) -> None:
        """The final plan (a plan file as JSON) in the recording."""


class ScenePreparedJob(PreparedJob):
    """A built-in family's or a custom scene's task: its plans are animated in its scene."""

    scene: Scene

    def start_recording(self, recorder: Any) -> None:
        recorder.world(self.scene_dict)
        if hasattr(recorder, "plans_from"):  # animate each plan the moment the search finds it
            recorder.plans_from(lambda plan: recorded_plan(self.scene, plan))

    def plan_file(self, actions: Actions, **fields: Any) -> PlanFile:
        from domains.plan_file import build_plan_file

        return build_plan_file(self.scene, actions, **fields)

    def record_plan(self, recorder: Any, plan: dict[str, Any]) -> None:
        recorder.plan(plan)


class PackagePreparedJob(PreparedJob):
    """A domain package's problem: its plan files carry the concrete values; the recording logs text."""

    @property
    def worker_packages(self) -> tuple[str, ...]:
        return (str(self.scene_dict["package"]),)

    def start_recording(self, recorder: Any) -> None:
        recorder.event(f"domain package {self.scene_dict['package']}: problem {self.symbolic.problem.name}")

    def plan_file(self, actions: Actions, **fields: Any) -> PlanFile:
        from domains.plan_file import PlanFile

        return PlanFile.model_validate(self.plan_json(actions, **fields))

    def plan_json(self, actions: Actions, **fields: Any) -> dict[str, Any]:
        """Written from plain data (domains.plan_json): a package's job runs without pydantic."""
        from domains.plan_json import package_plan_json

        actions_of = self.symbolic.domain.actions.values()
        params: dict[str, Sequence[str]] = {a.name: [v for v, _ in a.params] for a in actions_of}
        return package_plan_json(self.scene_dict, params, actions, **fields)

    def record_plan(self, recorder: Any, plan: dict[str, Any]) -> None:
        from domains.plan_json import action_text

        lines = (f"{i + 1}. {action_text(a)}" for i, a in enumerate(plan["actions"]))
        recorder.event("plan:\n" + "\n".join(lines))


def plan_actions(plan: Any) -> list[tuple[str, list[Any], list[str]]]:
    """The actions of a ``ConcretePlan`` as plan-file entries."""
    return [(s.name, list(s.values), list(s.symbols)) for s in plan.steps if s.type == "action"]


def recorded_plan(scene: Any, plan: Any) -> dict[str, Any]:
    """A plan the search found (a ``ConcretePlan``) as a plan file, for the recording's animation."""
    from domains.plan_file import build_plan_file

    return build_plan_file(scene, plan_actions(plan), cost=plan.cost).model_dump(mode="json")


def prepare(
    task: Any, optimistic: dict[str, float] | None = None, *, problem_file: str | None = None
) -> PreparedJob:
    """Prepare ``task`` (a TaskSpec or its dict) by its domain: the scene or problem built and validated, its
    symbolic task and its state model. ``optimistic``: function name -> the value its terms take before the
    streams run (a job's ``optimistic_values``), checked against the functions the task declares.
    ``problem_file``: the name of a package problem's file, for messages. JobInputError says what is
    wrong."""
    data = task.model_dump() if hasattr(task, "model_dump") else dict(task)
    row = DOMAINS.get(str(data.get("family")))
    if row is None or row.prepare is None:
        known = ", ".join(n for n, d in DOMAINS.items() if d.prepare is not None)
        raise JobInputError(f"unknown task family {data.get('family')!r}; known: {known}")
    module, function = row.prepare.split(":")
    prepared: PreparedJob = getattr(importlib.import_module(module), function)(
        data, optimistic, problem_file=problem_file
    )
    return prepared


def optimistic_values(task: Any, given: dict[str, float]) -> dict[str, float]:
    """``given`` (function name -> value) by lower-case name, each a function the task declares and a
    non-negative number; a JobInputError names the first that is not."""
    declared = (set(task.domain.function_params) | {f.name for f in task.costs.functions}) - {"total-cost"}
    out: dict[str, float] = {}
    for key, value in given.items():
        name = str(key).strip().lower()
        if name not in declared:
            known = ", ".join(sorted(declared)) or "none"
            raise JobInputError(
                f"optimistic value {key!r}: the task declares no such function (declared: {known})"
            )
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
            or value < 0
        ):
            raise JobInputError(f"optimistic value {key!r}: {value!r} is not a non-negative number")
        out[name] = float(value)
    return out
