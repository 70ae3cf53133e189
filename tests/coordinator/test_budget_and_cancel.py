"""A job's budget and its cancel reach into the skeleton stage (issue 24): a large problem no longer keeps
the expansion, relaxed closure or grounding running past them, and a budget too short for the first
skeleton says so instead of "found no symbolic plan (check the goal and the PDDL)".

The large problem is blocks1d with 3,000 extra configurations: every pair is a move, so one relaxed
closure and one grounding of it take minutes here (measured: 400 of them took 66 s for the first skeleton
request against a 60 s budget). The tests wait for conditions (the outcome, the producer's thread gone)
with bounds far below that, never for durations.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from services.coordinator.evaluator_factory import evaluator_factory
from services.coordinator.pipeline import run_pipeline
from services.coordinator.spec import JobOutcome, JobSpec

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "blocks1d" / "problems"
pytestmark = pytest.mark.timeout(240)


def large_job(budget_s: float, confs: int = 3000) -> JobSpec:
    problem = (EXAMPLE / "blocked.pddl").read_text()
    names = " ".join(f"c{i}" for i in range(confs))
    problem = problem.replace("(:objects a b pa pb grey red q0)", f"(:objects a b pa pb grey red q0 {names})")
    problem = problem.replace("(Conf q0)", "(Conf q0) " + " ".join(f"(Conf c{i})" for i in range(confs)))
    values = json.loads((EXAMPLE / "blocked.json").read_text())
    values.update({f"c{i}": i / confs for i in range(confs)})
    task = {"family": "package", "package": "examples.blocks1d", "problem": problem, "values": values}
    return JobSpec.model_validate({"task": task, "budget_s": budget_s, "k": 5})


def producers() -> set[threading.Thread]:
    return {t for t in threading.enumerate() if t.name == "etamp-skeletons"}


def wait_until(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"{what} within {timeout_s} s"
        time.sleep(0.05)


def run(spec: JobSpec, cancel: threading.Event | None = None, progress=None) -> JobOutcome:
    with evaluator_factory() as factory:
        return run_pipeline(spec, factory, cancel=cancel, progress=progress)


def test_the_budget_stops_a_long_grounding_and_the_reason_says_so():
    others = producers()  # of earlier tests in this process (a producer may wait on a planner's budget)
    # 10 s: far more than reading and checking the problem takes on a loaded machine, far less than its
    # grounding would
    outcome = run(large_job(budget_s=10.0))
    assert outcome.status == "failed"
    assert outcome.reason.startswith("the budget of 10 s ran out before the skeleton stage found a first")
    assert "expanding and grounding the symbolic task" in outcome.reason and "3007 objects" in outcome.reason
    assert "check the goal and the PDDL" not in outcome.reason
    # the producer's thread stops at its checkpoint, not after the minutes its grounding would take
    wait_until(lambda: not producers() - others, 60, "the skeleton producer stopped")


def test_a_cancel_stops_the_skeleton_stage_of_a_large_problem():
    others = producers()
    cancel = threading.Event()
    phases: list[str] = []
    result: list[JobOutcome] = []
    job = threading.Thread(
        target=lambda: result.append(
            run(large_job(budget_s=600.0), cancel, lambda p: phases.append(p["phase"]))
        )
    )
    job.start()
    wait_until(lambda: "search" in phases, 60, "the search started (the producer grounding)")
    assert producers() - others, "the skeleton producer runs"
    cancel.set()
    job.join(60)
    assert not job.is_alive() and result[0].status == "cancelled", result
    wait_until(lambda: not producers() - others, 60, "the skeleton producer stopped")


@pytest.mark.parametrize(("family", "bodies", "budget_s"), [("transport", 2, 0.01), ("cook", 8, 0.1)])
def test_a_budget_shorter_than_the_first_skeleton_is_named_as_the_reason(family, bodies, budget_s):
    outcome = run(
        JobSpec.model_validate({"task": {"family": family, "bodies": bodies}, "budget_s": budget_s})
    )
    assert outcome.status == "failed"
    assert outcome.reason.startswith(f"the budget of {budget_s:g} s ran out "), outcome.reason
    # before the first skeleton, or (a loaded machine) already while the task was read and checked
    assert "before the skeleton stage" in outcome.reason and "found no symbolic plan" not in outcome.reason
