"""The tree search on domain packages (issue 27): a search that does not spin. Real packages (the fill1d
example, a variant of it whose grasp is a continuous decision), the real skeleton producer and the package
evaluator in this process; the requests it receives are recorded to check what the search asked."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

from domains.package_eval import PackageWorld
from services.coordinator.problem import prepare_package
from services.planner import plan
from services.planner.evaluation import EvalRequest, EvalResult
from services.planner.in_process import InProcessEvaluator

REPO = Path(__file__).resolve().parents[2]
FILL = REPO / "examples" / "fill1d"
pytestmark = pytest.mark.timeout(240)


def _run(package: str, seed: int, budget_s: float = 60.0, **kw):
    problem = (FILL / "problems" / "fill.pddl").read_text()
    values = json.loads((FILL / "problems" / "fill.json").read_text())
    job = prepare_package(package, problem, values)
    world = PackageWorld(job.scene_dict)
    asked: list[EvalRequest] = []

    def evaluate(request: EvalRequest) -> EvalResult:
        asked.append(request)
        return world.evaluate(request)

    with InProcessEvaluator(evaluate) as evaluator:
        result = plan(job.symbolic, job.model, evaluator, budget_s=budget_s, seed=seed, **kw)
    return job, result, asked


def test_fill1d_plans_and_one_output_streams_are_not_asked_past_their_end():
    # c fills red; a and b both go there: c makes room, and a must stand near one end of red
    _job, result, asked = _run("examples.fill1d", seed=1)
    assert result.status == "succeeded", result.reason
    placed = [s for s in result.plan.steps if s.type == "action" and s.name == "place"]
    assert {s.values[1]["name"] for s in placed} >= {"a", "b", "c"}
    # ik, grasp and motion have one output each: every instance is asked for sample 0, and at most once
    # past it (which shows the generator ended); tests are asked once per instance and state
    past: dict[tuple, int] = {}
    for r in asked:
        if r.stream in ("ik", "grasp", "motion") and r.index > 0:
            key = (r.stream, json.dumps(r.inputs))
            past[key] = past.get(key, 0) + 1
    assert all(n == 1 for n in past.values()), past
    tests = [
        (r.stream, json.dumps(r.inputs), json.dumps(r.state)) for r in asked if r.stream.startswith("test")
    ]
    assert len(tests) == len(set(tests))
    stats = result.stats
    assert stats["evaluations_per_iteration"] > 0 and "idle_iterations" in stats and "waiting_s" in stats


def test_the_same_seed_gives_the_same_plan():
    plans = [json.dumps(_run("examples.fill1d", seed=3)[1].plan.to_json(), sort_keys=True) for _ in range(2)]
    assert plans[0] == plans[1]


def _variant(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, body: str) -> str:
    """A package ``name`` (importable for this test) with ``body`` as its __init__.py."""
    pkg = tmp_path / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from pathlib import Path\n" + textwrap.dedent(body))
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


GRASP_AS_DECISION = """
from examples.fill1d import *  # noqa: F403
from examples.fill1d import DOMAIN_PDDL, STREAM_PDDL, STREAMS, FUNCTIONS
import examples.fill1d as _base
DOMAIN_PDDL = str(Path(_base.__file__).parent / "domain.pddl")
STREAM_PDDL = str(Path(_base.__file__).parent / "stream.pddl")
DECISIONS = {"sample-pose": "continuous", "grasp": "continuous"}  # the grasp, a constant, as a decision
"""


def test_a_decision_over_a_one_output_stream_closes_after_its_one_output(tmp_path, monkeypatch):
    _job, result, asked = _run(_variant(tmp_path, monkeypatch, "fill1d_grasp_decision", GRASP_AS_DECISION), 1)
    assert result.status == "succeeded", result.reason
    # the first request for 8 candidates brought 1: the decision has that one choice, and is never asked again
    grasps = [r for r in asked if r.stream == "grasp"]
    assert grasps and all(r.index == 0 for r in grasps)
    assert len(grasps) == len({json.dumps(r.inputs) for r in grasps})


IK_FAILS_SOMETIMES = """
from examples.fill1d import *  # noqa: F403
import examples.fill1d as _base
DOMAIN_PDDL = str(Path(_base.__file__).parent / "domain.pddl")
STREAM_PDDL = str(Path(_base.__file__).parent / "stream.pddl")


def ik(block, pose, grasp):  # no configuration above a quarter of b's placements
    if block["name"] == "b" and round(pose * 10000) % 4 == 1:
        return
    yield (round(pose, 6),)


STREAMS = {**_base.STREAMS, "ik": ik}
"""


def test_a_known_failure_under_a_new_node_is_a_child_and_the_search_does_not_spin(tmp_path, monkeypatch):
    # b's placement decision sits under each of a's placements; its first sample (the same instance and
    # index, a cache hit) fails ik, known from the first branch: the new node got no child at all, closed
    # with nothing to walk to, and its parent's widening never grew (PDDLStream's kuka, seed 2: 524,067
    # walks in 30 s, 6 iterations). Now the known failure is its one child.
    _job, result, _asked = _run(_variant(tmp_path, monkeypatch, "fill1d_ik_fails", IK_FAILS_SOMETIMES), 1)
    assert result.status == "succeeded", result.reason
    assert result.stats["closed_walks"] == 0, result.stats
