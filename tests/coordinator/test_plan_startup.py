"""`etamp plan` on a domain package starts without pydantic (issue 27: it is the HTTP edge's): the flags
become plain data (services.coordinator.job) where they are certainly valid, and the plan file is written
from plain data (domains.plan_json). What each writes is what the pydantic models would have made of it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pytest

from services.coordinator.job import INT_BOUNDS, MAX_BUDGET_S, JobParams, plain_job_spec

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "bench" / "packages" / "tiny"

PLAN = """
import json, sys
from services.cli import main
rc = main(sys.argv[1:])
print(json.dumps({"rc": rc, "modules": sorted(sys.modules)}), file=sys.stderr)
"""


@pytest.mark.timeout(120)
def test_plan_on_a_package_imports_no_pydantic(tmp_path: Path) -> None:
    shutil.copytree(TINY, tmp_path / "tinypkg")
    out = tmp_path / "plan.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join((str(tmp_path), str(REPO)))}
    cmd = [sys.executable, "-c", PLAN, "plan", "--package", "tinypkg"]
    cmd += ["--problem", str(TINY / "problem.pddl"), "--values", str(TINY / "values.json"), "--out", str(out)]
    res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=100)
    report = json.loads(res.stderr.strip().splitlines()[-1])
    assert report["rc"] == 0, res.stdout + res.stderr
    modules = set(report["modules"])
    assert not {m for m in modules if m == "pydantic" or m.startswith(("pydantic.", "pydantic_core"))}
    assert not {"domains.scene", "domains.plan_file", "services.coordinator.spec"} & modules
    assert not {"numpy", "pybullet", "rerun"} & modules
    plan = json.loads(out.read_text())
    assert plan["status"] == "succeeded" and [a["name"] for a in plan["actions"]] == ["visit"]

    from domains.plan_file import PlanFile  # the reader takes what the plain writer wrote, unchanged

    assert json.dumps(PlanFile.model_validate(plan).model_dump(mode="json")) == json.dumps(plan)


def _spec_dump(task: dict[str, Any], fields: dict[str, Any]) -> dict[str, Any] | None:
    """What the service's model makes of the fields, or None where it refuses them."""
    from pydantic import ValidationError

    from services.coordinator.spec import JobSpec

    try:
        return JobSpec(task=task, **fields).model_dump()
    except ValidationError:
        return None


def _cases() -> list[tuple[dict[str, Any], dict[str, Any]]]:
    package = {"family": "package", "package": "examples.blocks1d", "problem": "(define)", "values": {}}
    named = {"family": "package", "package": "examples.pddlstream_tamp", "problem_name": "mirror", "seed": 3}
    tasks: list[dict[str, Any]] = [
        package,
        named,
        {**named, "values": {"a": 1}},
        {**named, "problem": "(define)"},
        {**named, "package": "1bad"},
        {**named, "package": "ok.name\n"},
        {**named, "package": "a" * 201},
        {**named, "problem_name": ""},
        {**named, "seed": -1},
        {**named, "seed": 2**31},
        {**named, "seed": True},
        {**named, "extra": 1},
        {**package, "problem": ""},
        {**package, "values": {"pa": [0.2, (1, 2)]}},
        {"family": "package", "package": "x"},
        {"family": "transport", "seed": 0, "bodies": 2},
        {"family": "transport", "seed": 0},
        {"family": "transport", "seed": 0, "bodies": 7},
        {"family": "transport", "seed": 0, "bodies": 0},
        {"family": "cook", "seed": 5, "bodies": 8},
        {"family": "cook", "seed": 5, "bodies": 2.0},
        {"family": "regrasp", "seed": 1},
        {"family": "regrasp", "seed": 1, "bodies": 1},
        {"family": "custom", "scene": {}},
        {"family": "sleep", "seed": 0},
    ]
    base = {"k": 50, "budget_s": 60.0, "stop": "first", "seed": 0, "in_flight": None, "max_skeletons": None}
    out = [(task, {**base, "optimistic_values": {}}) for task in tasks]
    for name, (least, greatest) in INT_BOUNDS.items():
        for value in (least - 1, least, greatest, greatest + 1, True, float(least), str(least)):
            out.append((named, {**base, name: value}))
    for budget in (0.0, 1e-9, 1, MAX_BUDGET_S, MAX_BUDGET_S + 1, float("inf"), float("nan"), True, "5"):
        out.append((named, {**base, "budget_s": budget}))
    for stop in ("budget", "never"):
        out.append((named, {**base, "stop": stop}))
    for optimistic in ({"dist": 0}, {"dist": 0.5}, {"dist": -1.0}, {"dist": float("inf")}, {"dist": True}):
        out.append((named, {**base, "optimistic_values": optimistic}))
    out.append((named, {**base, "directed": False}))
    out.append((named, {**base, "directed": 1}))
    return out


@pytest.mark.parametrize(("task", "fields"), _cases())
def test_the_plain_spec_is_what_the_model_makes_or_none(task: dict[str, Any], fields: dict[str, Any]) -> None:
    plain = plain_job_spec(task, **fields)
    model = _spec_dump(task, fields)
    if plain is None:
        return  # etamp plan asks the model: its message, or its spec
    assert model is not None, "the plain path accepted what the service's model refuses"
    assert asdict(plain) == model
    assert list(plain.task) == list(model["task"])  # the fields in the model's order


def test_the_flags_of_every_family_and_package_take_the_plain_path() -> None:
    for task in (
        {"family": "transport", "seed": 2, "bodies": 6},
        {"family": "cook", "seed": 0, "bodies": 1},
        {"family": "regrasp", "seed": 0},
        {"family": "package", "package": "examples.pddlstream_tamp", "problem_name": "mirror", "seed": 0},
        {"family": "package", "package": "examples.blocks1d", "problem": "(define)", "values": {"a": 1}},
    ):
        plain = plain_job_spec(task, k=3, budget_s=60.0, optimistic_values={"dist": 1.0})
        assert isinstance(plain, JobParams) and asdict(plain) == _spec_dump(
            task, {"k": 3, "budget_s": 60.0, "optimistic_values": {"dist": 1.0}}
        )


@pytest.mark.timeout(300)
def test_the_in_process_evaluator_evaluates_in_the_prepared_world(monkeypatch: pytest.MonkeyPatch) -> None:
    """etamp plan's in-process evaluator takes the world the job's preparation built (the kitchen
    package's pybullet world: built once, not twice), and plans what an evaluator of its own world plans."""
    from domains.package_eval import PackageBackend
    from services.coordinator.in_process_worlds import InProcessWorldEvaluator, InProcessWorlds
    from services.coordinator.pipeline import run_pipeline

    kitchen = REPO / "examples" / "kitchen" / "problems"
    task = {
        "family": "package",
        "package": "examples.kitchen",
        "problem": (kitchen / "cook2.pddl").read_text(),
        "values": json.loads((kitchen / "cook2.json").read_text()),
    }
    spec = plain_job_spec(task, budget_s=120.0)
    assert spec is not None
    built: list[object] = []
    original = PackageBackend.build_world

    def counted(self: PackageBackend, scene: dict[str, Any]) -> Any:
        built.append(scene)
        return original(self, scene)

    monkeypatch.setattr(PackageBackend, "build_world", counted)
    shared = run_pipeline(spec, InProcessWorlds())
    assert shared.status == "succeeded", shared.reason
    assert len(built) == 1  # the preparation's world, evaluated in by the search too
    own = run_pipeline(spec, lambda scene: InProcessWorldEvaluator(scene))
    assert len(built) == 3  # a world of its own: built again
    assert shared.plan is not None and own.plan is not None
    assert shared.plan["actions"] == own.plan["actions"] and shared.plan["cost"] == own.plan["cost"]


def test_the_json_outcome_is_what_the_model_printed() -> None:
    """`etamp plan --json` prints the plain outcome as the pydantic JobOutcome model printed it."""
    from pydantic import BaseModel, Field

    from services.coordinator.cli_plan import outcome_json
    from services.coordinator.job import JobOutcome, JobStatus

    class Model(BaseModel):  # JobOutcome as it was: a pydantic model
        status: JobStatus
        reason: str | None = None
        warning: str | None = None
        plan: dict[str, Any] | None = None
        stats: dict[str, Any] = Field(default_factory=dict)

    fields: dict[str, Any] = {
        "status": "succeeded",
        "warning": "stopped early: é",
        "plan": {"cost": 1e-5, "actions": [{"values": (1, 2.5e16)}], "inf": float("inf")},
        "stats": {"elapsed_s": 0.1 + 0.2, "n": 3},
    }
    assert outcome_json(JobOutcome(**fields)) == Model(**fields).model_dump_json(indent=1)
    assert outcome_json(JobOutcome("failed", "why")) == Model(status="failed", reason="why").model_dump_json(
        indent=1
    )
