"""A planning job as the coordinator runs it, in plain data: no pydantic (``etamp plan`` starts without it).

The HTTP edge validates requests against the pydantic models of ``services.coordinator.spec``; their bounds
and patterns are the constants here, so the two cannot drift. :func:`plain_job_spec` is the fast path of
``etamp plan``: it accepts only what those models certainly accept, and turns it into exactly what they
would have made of it (``JobSpec(...).model_dump()``, a test holds the two together); anything else it
leaves to the models, whose messages name the field. :class:`JobOutcome` is what a job ends with.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Literal

from domains.families import FAMILIES

MAX_K = 1000
MAX_BUDGET_S = 3600.0  # budget_s: > 0 and at most this
MAX_PROBLEM_CHARS = 200_000
MAX_NAME_CHARS = 200  # a package's module name, a problem_name
MAX_SEED = 2**31 - 1
# the job's integers: field -> (least, greatest) allowed
INT_BOUNDS: dict[str, tuple[int, int]] = {
    "k": (1, MAX_K),
    "max_skeletons": (1, 100_000),
    "seed": (0, MAX_SEED),
    "in_flight": (1, 256),
}
PACKAGE_NAME = r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*"  # a module name (the schema anchors it)
SCENE_TASKS = ("transport", "cook", "regrasp")  # the families a task names by family, seed (and bodies)
STOPS = ("first", "budget")

JobStatus = Literal["succeeded", "failed", "cancelled"]


@dataclass
class JobOutcome:
    status: JobStatus
    reason: str | None = None  # for failed: what went wrong and what to try
    # for succeeded: set when the search stopped before its budget or first plan for a reason other than
    # the user's (workers unreachable, the node limit), so a degraded result is never a plain success
    warning: str | None = None
    plan: dict[str, Any] | None = None  # the plan file (see `etamp plan --out`)
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class JobParams:
    """A job that :func:`plain_job_spec` checked: the fields of ``spec.JobSpec``, its task as the dict the
    model dumps (what ``domains.prepare.prepare`` takes)."""

    task: dict[str, Any]
    k: int = 50
    max_skeletons: int | None = None
    budget_s: float = 60.0
    stop: Literal["first", "budget"] = "first"
    seed: int = 0
    in_flight: int | None = None
    directed: bool = True
    optimistic_values: dict[str, float] = field(default_factory=dict)


def plain_job_spec(
    task: dict[str, Any],
    *,
    k: Any = 50,
    max_skeletons: Any = None,
    budget_s: Any = 60.0,
    stop: Any = "first",
    seed: Any = 0,
    in_flight: Any = None,
    directed: Any = True,
    optimistic_values: Any = None,
) -> JobParams | None:
    """The job these fields describe when it is certainly valid, else None (ask ``spec.JobSpec``: its
    messages say what is wrong). Conservative: None for some jobs the model accepts is fine, never a
    JobParams for one it refuses."""
    plain_task = _task(task)
    optimistic = {} if optimistic_values is None else optimistic_values
    if (
        plain_task is None
        or not _int(k, "k")
        or not (max_skeletons is None or _int(max_skeletons, "max_skeletons"))
        or not _number(budget_s)
        or not 0 < budget_s <= MAX_BUDGET_S
        or stop not in STOPS
        or not _int(seed, "seed")
        or not (in_flight is None or _int(in_flight, "in_flight"))
        or type(directed) is not bool
        or type(optimistic) is not dict
        or not all(type(n) is str and _number(v) and v >= 0 for n, v in optimistic.items())
    ):
        return None
    return JobParams(
        task=plain_task,
        k=k,
        max_skeletons=max_skeletons,
        budget_s=float(budget_s),
        stop=stop,
        seed=seed,
        in_flight=in_flight,
        directed=directed,
        optimistic_values={n: float(v) for n, v in optimistic.items()},
    )


def _int(value: Any, name: str) -> bool:
    least, greatest = INT_BOUNDS[name]
    return type(value) is int and least <= value <= greatest


def _number(value: Any) -> bool:
    return type(value) in (int, float) and math.isfinite(value)


def _name(value: Any, most: int) -> bool:
    return type(value) is str and 1 <= len(value) <= most


def _task(task: Any) -> dict[str, Any] | None:
    """The task as the model dumps it (its fields in their order, defaults filled in), or None."""
    if type(task) is not dict:
        return None
    family = task.get("family")
    seed = task.get("seed", 0)
    if family in SCENE_TASKS:
        fam = FAMILIES[family]
        allowed = {"family", "seed"} if fam.fixed_bodies else {"family", "seed", "bodies"}
        bodies = task.get("bodies", fam.default_bodies)
        if set(task) - allowed or not _int(seed, "seed"):
            return None
        if fam.fixed_bodies:
            return {"seed": seed, "family": family}
        if type(bodies) is not int or not fam.min_bodies <= bodies <= fam.max_bodies:
            return None
        return {"seed": seed, "family": family, "bodies": bodies}
    if family != "package":
        return None  # custom scenes (domains.scene's models check them) and unknown families
    fields = {"family", "package", "problem", "values", "problem_name", "seed"}
    package, problem, name = task.get("package"), task.get("problem"), task.get("problem_name")
    values = task.get("values", {})
    if (
        set(task) - fields
        or not isinstance(package, str)
        or not _name(package, MAX_NAME_CHARS)
        or re.fullmatch(PACKAGE_NAME, package) is None
        or not (problem is None or _name(problem, MAX_PROBLEM_CHARS))
        or not (name is None or _name(name, MAX_NAME_CHARS))
        or (problem is None) == (name is None)
        or type(values) is not dict
        or not all(type(key) is str for key in values)
        or (name is not None and values)
        or not _int(seed, "seed")
    ):
        return None
    return {
        "family": family,
        "package": package,
        "problem": problem,
        "values": dict(values),
        "problem_name": name,
        "seed": seed,
    }


def task_field(task: Any, name: str, default: Any = None) -> Any:
    """A field of a task, a model's or a dict's."""
    return task.get(name, default) if isinstance(task, dict) else getattr(task, name, default)
