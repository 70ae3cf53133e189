"""Domain packages end to end (issue 14): the interface's errors, exit codes, the example through the CLI
in process and over Zenoh workers, replay of its plan, seeding; with the real planner and real workers."""

from __future__ import annotations

import json
import subprocess
import textwrap
from pathlib import Path

import pytest

from domains.package import PackageError, decision_kinds, load, resolve_values
from domains.package_eval import PackageWorld, StreamBroken
from domains.package_replay import replay
from services.planner.evaluation import EvalRequest
from tests.domains.package_support import etamp, write_package

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "blocks1d"
pytestmark = pytest.mark.timeout(240)


def plan_example(
    *extra: str,
    problem: Path = EXAMPLE / "problems" / "blocked.pddl",
    values: Path = EXAMPLE / "problems" / "blocked.json",
    **kw,
) -> subprocess.CompletedProcess[str]:
    return etamp(
        "plan",
        "--package",
        kw.pop("package", "examples.blocks1d"),
        "--problem",
        str(problem),
        "--values",
        str(values),
        "--budget",
        "60",
        *extra,
        **kw,
    )


def test_the_continuous_example_plans_moving_the_blocker_first_and_its_plan_replays(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    res = plan_example("--out", str(out))
    assert res.returncode == 0, res.stdout + res.stderr
    plan = json.loads(out.read_text())
    picks = [a["symbols"][0] for a in plan["actions"] if a["name"] == "pick"]
    assert picks == ["b", "a"]  # b fills the red region: it makes room first
    placed_a = [a for a in plan["actions"] if a["name"] == "place" and a["symbols"][0] == "a"][-1]
    x = placed_a["values"]["p"]
    assert 0.6 <= x - 0.05 <= x + 0.05 <= 0.75  # inside red
    assert placed_a["values"]["b"] == {"name": "a", "width": 0.1}  # actions carry the concrete values
    assert placed_a["args"] == [placed_a["values"][k] for k in ("b", "p", "q")]  # args: the values, in order
    # the plan's cost is the domain's total-cost on the concrete values: 1 per pick and place, Dist per move
    moved = sum(abs(a["values"]["q2"] - a["values"]["q1"]) for a in plan["actions"] if a["name"] == "move")
    assert plan["cost"] == pytest.approx(4 + moved) and moved > 0
    assert replay(plan) == []
    broken = json.loads(out.read_text())
    broken["actions"] = broken["actions"][:-1]
    assert replay(broken) == ["the goal does not hold at the end: (in a red) is false"]


def test_action_costs_on_concrete_values() -> None:
    """The generic model prices an action as its (increase (total-cost) E): FUNCTIONS, the problem's
    numeric :init, numbers and arithmetic; a term with no value is an error naming it."""
    from services.planner.generic_model import GenericModel
    from services.planner.skeletons import SymbolicTask

    domain = textwrap.dedent("""\
        (define (domain priced) (:requirements :strips :action-costs)
          (:predicates (At ?q) (Conf ?q))
          (:functions (Dist ?a ?b) (Toll ?a) (total-cost))
          (:action go :parameters (?a ?b) :precondition (and (At ?a) (Conf ?b))
            :effect (and (At ?b) (not (At ?a)) (increase (total-cost) (+ (* 2 (Dist ?a ?b)) (Toll ?a))))))""")
    stream = "(define (stream priced) (:function (Dist ?a ?b) (and (Conf ?a) (Conf ?b))))"
    problem = (
        "(define (problem p) (:domain priced) (:objects q0 q1) (:init (At q0) (Conf q0) (Conf q1) "
        "(= (Toll q0) 0.5)) (:goal (At q1)) (:metric minimize (total-cost)))"
    )
    task = SymbolicTask.from_texts(domain, stream, problem)
    model = GenericModel(task, {"q0": 1.0, "q1": 4.0}, {}, functions={"Dist": lambda a, b: abs(a - b)})
    assert model.action_cost("go", (1.0, 4.0)) == pytest.approx(2 * 3.0 + 0.5)
    with pytest.raises(ValueError, match=r"\(toll \.\.\.\) has no value"):
        model.action_cost("go", (4.0, 1.0))  # no Toll for q1 in :init
    with pytest.raises(ValueError, match="not a non-negative number"):
        GenericModel(task, {"q0": 1.0, "q1": 4.0}, {}, functions={"dist": lambda a, b: -1.0}).action_cost(
            "go", (1.0, 4.0)
        )


def test_the_example_plans_the_same_through_zenoh_workers(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    res = plan_example("--workers", "1", "--out", str(out), "--json")
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    outcome = json.loads(res.stdout)
    assert outcome["stats"]["workers"]["completed"] > 0  # evaluated by the worker process, not in process
    assert replay(json.loads(out.read_text())) == []


def test_exit_codes_no_plan_and_bad_input(tmp_path: Path) -> None:
    values = json.loads((EXAMPLE / "problems" / "blocked.json").read_text())
    narrow = tmp_path / "narrow.json"
    narrow.write_text(json.dumps({**values, "red": [0.6, 0.65]}))  # block a (0.1 wide) fits nowhere in red
    res = plan_example("--json", "--budget", "5", values=narrow)  # optimistically, a grey pose may lie in red
    assert res.returncode == 1, res.stdout[-2000:] + res.stderr[-2000:]
    outcome = json.loads(res.stdout)
    assert outcome["status"] == "failed" and outcome["reason"].startswith("no concrete plan within")
    assert "sample-pose(a, red), which can never succeed" not in outcome["reason"]  # other ways stay open
    assert any("sample-pose(a, red)" in d for d in outcome["stats"]["skeleton_stage"]["dead"])
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({**values, "green": [0, 1]}))
    res = plan_example(values=wrong)
    assert res.returncode == 2 and "values names 'green', which is not an object" in res.stderr
    assert "Traceback" not in res.stderr
    bad_pddl = tmp_path / "bad.pddl"
    bad_pddl.write_text(
        (EXAMPLE / "problems" / "blocked.pddl").read_text().replace("(AtConf q0)", "(AtConf q0 q0)")
    )
    res = plan_example(problem=bad_pddl)
    assert res.returncode == 2 and "bad.pddl:" in res.stderr and "atconf" in res.stderr.lower()
    res = etamp("plan", "--package", "no.such.package", "--problem", str(bad_pddl))
    assert res.returncode == 2 and "cannot be imported" in res.stderr


def _broken_package(root: Path, name: str, body: str) -> Path:
    return write_package(root, name, EXAMPLE, body)


BASE = """
from examples.blocks1d import STREAMS as _S, FUNCTIONS, DECISIONS
DOMAIN_PDDL, STREAM_PDDL = "domain.pddl", "stream.pddl"
STREAMS = dict(_S)
"""


@pytest.mark.parametrize(
    ("body", "code", "message"),
    [
        (
            "def ik(block, pose):\n    raise ZeroDivisionError('oops')\n"
            "    yield\nSTREAMS['inverse-kinematics'] = ik\n",
            1,
            "stream 'inverse-kinematics' of domain package 'brokenpkg' raised ZeroDivisionError: oops",
        ),
        (
            "def ik(block, pose):\n    yield (pose, pose)\nSTREAMS['inverse-kinematics'] = ik\n",
            1,
            "stream 'inverse-kinematics' of 'brokenpkg' yielded 2 value(s); its :outputs declare 1",
        ),
        (
            "def ik(block, pose):\n    yield pose\nSTREAMS['inverse-kinematics'] = ik\n",
            1,
            "yield a tuple of its 1 output value(s)",
        ),
        ("del STREAMS['test-cfree']\n", 2, "STREAMS has no function for test-cfree"),
        (
            "STREAMS['test-region'] = lambda b, p, r: 'yes'\n",
            1,
            "test stream 'test-region' of 'brokenpkg' returned str",
        ),
    ],
)
def test_a_stream_that_breaks_the_contract_stops_the_job_naming_it(
    tmp_path: Path, body: str, code: int, message: str
) -> None:
    root = _broken_package(tmp_path, "brokenpkg", BASE + body)
    res = plan_example(
        "--json" if code == 1 else "--budget=60", package="brokenpkg", pythonpath=root, timeout=120
    )
    assert res.returncode == code, res.stdout[-2000:] + res.stderr[-2000:]
    text = res.stdout if code == 1 else res.stderr
    assert message in text, text[-2000:]
    if code == 1:
        outcome = json.loads(res.stdout)
        assert outcome["stats"]["search"]["stopped_by"] == "evaluator unavailable"  # at once, no hang


def test_generators_are_seeded_per_instance_and_resumed_in_any_order() -> None:
    values = json.loads((EXAMPLE / "problems" / "blocked.json").read_text())
    scene = {"family": "package", "package": "examples.blocks1d", "values": values}
    block, region = values["a"], values["grey"]

    def sample(world: PackageWorld, index: int, seed: int = 11) -> float:
        req = EvalRequest("sample-pose", (block, region), None, seed=index, index=index, instance_seed=seed)
        return world.evaluate(req).outputs[0][0]

    fresh = [sample(PackageWorld(scene), i) for i in range(4)]  # each from a new generator, skipped ahead
    resumed = PackageWorld(scene)
    in_order = [sample(resumed, i) for i in (3, 0, 1, 2)]  # one live generator, asked out of order
    assert in_order == [fresh[3], fresh[0], fresh[1], fresh[2]]
    assert len(set(fresh)) == 4 and sample(PackageWorld(scene), 0, seed=12) != fresh[0]


def test_interface_checks_name_what_to_fix(tmp_path: Path) -> None:
    with pytest.raises(PackageError, match="not a module name"):
        load("not a module")
    with pytest.raises(PackageError, match="values names 'c', which is not an object"):
        resolve_values(["a", "b"], {"A": 1, "c": 2})
    assert resolve_values(["a", "b"], {"A": 1}) == {"a": 1}  # case-insensitive, as PDDL names
    pkg = load("examples.blocks1d")
    from services.planner.skeletons import SymbolicTask

    task = SymbolicTask.from_texts(
        pkg.domain_text, pkg.stream_text, (EXAMPLE / "problems" / "blocked.pddl").read_text()
    )
    assert decision_kinds(pkg, task.streams) == {"sample-pose": "continuous"}
    pkg.decisions.clear()  # the documented default: free generators are continuous decisions
    try:
        assert decision_kinds(pkg, task.streams) == {"sample-pose": "continuous"}
    finally:
        pkg.decisions["sample-pose"] = "continuous"
    with pytest.raises(StreamBroken, match="not in STREAMS"):
        PackageWorld({"package": "examples.blocks1d", "values": {}}).evaluate(
            EvalRequest("teleport", (), None, seed=0)
        )


def test_skeletons_of_a_package_problem(capsys) -> None:
    from services.cli import main

    args = [
        "skeletons",
        "--package",
        "examples.blocks1d",
        "--problem",
        str(EXAMPLE / "problems" / "blocked.pddl"),
        "--values",
        str(EXAMPLE / "problems" / "blocked.json"),
        "--k",
        "5",
        "--json",
    ]
    assert main(args) == 0
    data = json.loads(capsys.readouterr().out)
    steps = [[s["name"] for s in sk["steps"]] for sk in data["skeletons"]]
    assert any("test-cfree" in names and names.index("test-cfree") < names.index("place") for names in steps)
    assert main(["skeletons", "--package", "examples.blocks1d", "--problem", "nope.pddl"]) == 2


def test_a_built_in_family_is_a_package_of_the_same_interface(tmp_path: Path) -> None:
    # transport through the generic package path: its PDDL, its values (the scene as CONTEXT), its pybullet
    # streams in the package convention, its own state model; the plan the independent validator accepts
    from domains.registry import make_model, make_scene
    from domains.scene import scene_to_json
    from domains.transport.problem import problem_pddl

    scene = make_scene("transport", 1, seed=0)
    values = {**make_model(scene).initial_values(), "scene": scene_to_json(scene)}
    (tmp_path / "p.pddl").write_text(problem_pddl(1))
    (tmp_path / "v.json").write_text(json.dumps(values))
    out = tmp_path / "plan.json"
    res = plan_example(
        "--out",
        str(out),
        package="domains.transport",
        problem=tmp_path / "p.pddl",
        values=tmp_path / "v.json",
    )
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    plan = json.loads(out.read_text())
    assert [a["name"] for a in plan["actions"]] == ["move_free", "pick", "move_holding", "place"]
    assert replay(plan) == []  # generic replay plus the family's validate hook (the independent validator)
