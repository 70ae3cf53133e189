"""A task's domain prepares it (domains/prepare.py), looked up in the one table; what the job does next it
asks of the prepared job, whatever the domain."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from domains.prepare import JobInputError, PackagePreparedJob, ScenePreparedJob, prepare

BLOCKS = Path(__file__).resolve().parents[2] / "examples" / "blocks1d" / "problems"


def _package_task(problem: str | None = None) -> dict[str, object]:
    return {
        "family": "package",
        "package": "examples.blocks1d",
        "problem": problem if problem is not None else (BLOCKS / "blocked.pddl").read_text(),
        "values": json.loads((BLOCKS / "blocked.json").read_text()),
    }


def test_a_family_task_is_prepared_by_its_scene() -> None:
    job = prepare({"family": "transport", "bodies": 2, "seed": 1})
    assert isinstance(job, ScenePreparedJob)
    assert job.worker_packages == ()
    assert job.scene_dict["family"] == "transport" and job.symbolic.name == "transport-2"
    plan = job.plan_file([], cost=0.0)  # a plan file of the scene, whatever its actions
    assert plan.scene == job.scene_dict


def test_a_package_task_is_prepared_by_its_package() -> None:
    job = prepare(_package_task(), {"Dist": 1.0})
    assert isinstance(job, PackagePreparedJob)
    assert job.worker_packages == ("examples.blocks1d",)
    assert job.scene_dict["family"] == "package" and job.scene_dict["values"]["pa"] == 0.2
    assert job.symbolic.costs.optimistic["dist"] == 1.0
    plan = job.plan_file([("move", [0.0, 0.2], ["q0", "pa"])], cost=0.2)
    assert plan.actions[0].name == "move" and plan.actions[0].symbols == ["q0", "pa"]


def test_a_package_problem_is_named_by_its_file_in_messages() -> None:
    with pytest.raises(JobInputError, match=r"blocked-broken\.pddl"):
        prepare(_package_task("(define (problem p"), problem_file="blocked-broken.pddl")


def test_a_family_no_job_takes_is_refused_naming_those_that_do() -> None:
    with pytest.raises(
        JobInputError, match="unknown task family 'sleep'; known: transport, cook, regrasp, custom"
    ):
        prepare({"family": "sleep"})
