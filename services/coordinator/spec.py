"""A planning job as data: what a user asks for (HTTP body, CLI flags) and what the coordinator returns.

The API validates requests against these models (422 names the field); the coordinator runs them. The
models say everything the schema can: the task union is told apart by a required ``family``, numbers are
strict (no ``true`` for 1, no ``"20"`` for 20; an integer is a fine number), and a custom task's scene is a
``domains.scene.Scene``. What a schema cannot say (a scene's geometry, a package's PDDL) is checked at
submission by the coordinator's own preparation of the task (``api/limits.py``).

The bounds are ``services.coordinator.job``'s constants; that module is the job in plain data (no pydantic):
``JobOutcome``, what a job ends with, and the fast path of ``etamp plan``'s flags.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict, model_validator

from domains.families import FAMILIES
from domains.scene import Scene
from services.coordinator.job import (
    INT_BOUNDS,
    MAX_BUDGET_S,
    MAX_K,
    MAX_NAME_CHARS,
    MAX_PROBLEM_CHARS,
    MAX_SEED,
    PACKAGE_NAME,
    JobOutcome,
    JobStatus,
)

__all__ = [
    "MAX_BUDGET_S",
    "MAX_K",
    "MAX_PROBLEM_CHARS",
    "CookTask",
    "CustomTask",
    "JobOutcome",
    "JobSpec",
    "JobStatus",
    "PackageTask",
    "RegraspTask",
    "TaskSpec",
    "TransportTask",
]

Int = Annotated[int, Strict()]  # not true for 1, not "5" for 5, not 2.0 for 2
Number = Annotated[float, Strict()]  # an integer is a fine number; a boolean or a string is not
Flag = Annotated[bool, Strict()]  # true or false, not 1 or "yes"


class _Task(BaseModel):
    model_config = ConfigDict(extra="forbid")
    seed: Int = Field(0, ge=0, le=MAX_SEED, description="seed of the random scene instance")


def _bodies(name: str) -> Any:
    """The ``bodies`` field of a family, from the one table (domains.families)."""
    fam = FAMILIES[name]
    return Field(fam.default_bodies, ge=fam.min_bodies, le=fam.max_bodies, description=fam.blurb)


class TransportTask(_Task):
    family: Literal["transport"]
    bodies: Int = _bodies("transport")


class CookTask(_Task):
    family: Literal["cook"]
    bodies: Int = _bodies("cook")


class RegraspTask(_Task):
    family: Literal["regrasp"]


class CustomTask(BaseModel):
    model_config = ConfigDict(extra="forbid")
    family: Literal["custom"]
    scene: Scene = Field(description="a scene description (GET /tasks has its JSON schema as scene_schema)")


class PackageTask(BaseModel):
    """A problem of a domain package (``domains/package.py``): PDDL problem text plus the concrete values of
    its objects, or the name of a problem of the package's ``PROBLEMS`` (Python ``(init, goal)``, made with
    ``seed``). Only packages on the service's allow-list run (``GET /tasks`` lists them)."""

    model_config = ConfigDict(extra="forbid")
    family: Literal["package"]
    package: str = Field(
        min_length=1,
        max_length=MAX_NAME_CHARS,
        pattern=f"^{PACKAGE_NAME}$",
        description="the domain package's module name, e.g. examples.blocks1d",
    )
    problem: str | None = Field(
        None,
        min_length=1,
        max_length=MAX_PROBLEM_CHARS,
        description="the PDDL problem text (or give problem_name)",
    )
    values: dict[str, Any] = Field(
        default_factory=dict,
        description="concrete values of the problem's objects by name (any JSON); "
        "an object without one stands for itself",
    )
    problem_name: str | None = Field(
        None,
        min_length=1,
        max_length=MAX_NAME_CHARS,
        description="a problem of the package's PROBLEMS (instead of problem and values)",
    )
    seed: Int = Field(0, ge=0, le=MAX_SEED, description="the seed a problem_name's function runs with")

    @model_validator(mode="after")
    def _one_problem(self) -> PackageTask:
        if (self.problem is None) == (self.problem_name is None):
            raise ValueError("give either problem (PDDL text, with its values) or problem_name")
        if self.problem_name is not None and self.values:
            raise ValueError("values go with problem; a problem_name brings its own")
        return self


TaskSpec = Annotated[
    TransportTask | CookTask | RegraspTask | CustomTask | PackageTask, Field(discriminator="family")
]


class JobSpec(BaseModel):
    """One planning job: the task plus the planner's hyperparameters."""

    model_config = ConfigDict(extra="forbid")
    task: TaskSpec
    k: Int = Field(
        50,
        ge=INT_BOUNDS["k"][0],
        le=INT_BOUNDS["k"][1],
        description="size of the first top-k batch of skeletons (more follow on demand)",
    )
    max_skeletons: Int | None = Field(
        None,
        ge=INT_BOUNDS["max_skeletons"][0],
        le=INT_BOUNDS["max_skeletons"][1],
        description="stop producing skeletons after this many (default: no ceiling; "
        "equal to k reproduces the paper's fixed top-k)",
    )
    budget_s: Number = Field(60.0, gt=0, le=MAX_BUDGET_S, description="wall-clock budget of the whole job")
    stop: Literal["first", "budget"] = Field(
        "first", description="stop at the first plan, or improve until the budget ends"
    )
    seed: Int = Field(0, ge=INT_BOUNDS["seed"][0], le=INT_BOUNDS["seed"][1], description="seed of the search")
    in_flight: Int | None = Field(
        None,
        ge=INT_BOUNDS["in_flight"][0],
        le=INT_BOUNDS["in_flight"][1],
        description="playouts in flight (default: sized to the workers)",
    )
    directed: Flag = Field(
        True,
        description="failure-directed skeleton choice: skeletons that move the objects "
        "a failure names first (issue 12; off: the paper's cost order)",
    )
    optimistic_values: dict[str, Annotated[float, Strict(), Field(ge=0, allow_inf_nan=False)]] = Field(
        default_factory=dict,
        description="function name -> the value its cost terms take before the streams run (over "
        "optimistic objects); default: the package's opt_fn, else 1",
    )
