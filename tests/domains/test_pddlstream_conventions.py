"""PDDLStream's conventions in the package interface (issue 28): the wrappers, numpy values, STREAM_INFO,
PROBLEMS, the checks at load, the per-evaluation timeout, replay in the plan's world; with the original
example examples/sorting2d through the CLI, in process and over Zenoh workers, and its plans replayed."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from domains.package import PackageError, as_arrays, decision_kinds, load
from domains.package_eval import PackageWorld
from domains.package_problem import python_problem, to_pddl
from domains.package_replay import replay
from domains.pddlstream import (
    And,
    Equal,
    Exists,
    Output,
    from_fn,
    from_gen_fn,
    from_list_fn,
    from_sampler,
    from_test,
)
from services.planner.evaluation import EvalRequest
from tests.domains.package_support import etamp, write_package

REPO = Path(__file__).resolve().parents[2]
SORTING = REPO / "examples" / "sorting2d"
pytestmark = pytest.mark.timeout(240)


def world(problem: str = "crowded") -> PackageWorld:
    text, values = python_problem(load("examples.sorting2d"), problem)
    return PackageWorld({"package": "examples.sorting2d", "problem": text, "values": values})


def request(stream: str, *inputs: object, index: int = 0, samples: int = 1) -> EvalRequest:
    return EvalRequest(stream, tuple(inputs), None, seed=3, index=index, samples=samples, instance_seed=3)


# ---- the wrappers -----------------------------------------------------------------------------------------
def test_the_wrappers_mean_what_pddlstream_means() -> None:
    gen = from_gen_fn(lambda x: iter([(x,), None, (x + 1,)]))
    assert list(gen(1)) == [(1,), None, (2,)]  # None: a sample without output
    assert list(from_fn(lambda x: (x * 2,))(3)) == [(6,)] and list(from_fn(lambda x: None)(3)) == []
    assert from_test(lambda x: np.bool_(x > 0))(1) is True and from_test(lambda x: x > 0)(-1) is False
    assert list(from_list_fn(lambda x: [(x,), (-x,)])(2)) == [(2,), (-2,)]
    assert list(from_list_fn(lambda x: None)(2)) == []
    sampled = from_sampler(lambda x: (x,), max_attempts=3)(5)
    assert list(sampled) == [(5,), (5,), (5,)]
    out = Output(np.zeros(2), cost=1.5)
    assert isinstance(out, tuple) and len(out) == 1 and out.cost == 1.5 and Output(7) == (7,)
    assert And(("P", "a")) == ("P", "a") and And(("P",), ("Q",)) == ("and", ("P",), ("Q",))
    assert Equal(("Cost",), 1) == ("=", ("Cost",), 1)


def test_numpy_inputs_and_outputs_of_a_numpy_package() -> None:
    w = world()
    hooks = w.evaluate(request("hooks", "P1", samples=10))  # from_list_fn: the whole list
    assert hooks.ok and len(hooks.outputs) == 3 and hooks.outputs[1] == [[0.0, 1.25]]
    reach = w.evaluate(request("reach", "P1", [-4.0, 0.0], [0.0, 1.25]))  # p + h on numpy arrays
    assert reach.ok and reach.outputs == [[[-4.0, 1.25]]]
    assert w.evaluate(request("reach", "P1", [-4.0, 0.0], [0.0, 1.25], index=1)).ok is False  # one output
    far = w.evaluate(request("plan-travel", [-4.0, 1.25], [12.0, 1.25]))  # from_fn returning None
    assert not far.ok and far.certain  # a function of its inputs without output: none ever
    assert w.evaluate(request("test-clear", "P1", [5.0, 0.0], "P2", [5.0, 0.0])).ok is False
    assert w.evaluate(request("test-clear", "P1", [-4.0, 0.0], "P2", [5.0, 0.0])).ok is True
    assert isinstance(as_arrays([[1, 2], [3, 4]]), np.ndarray) and as_arrays(["a", [1]])[0] == "a"
    assert load("examples.sorting2d").per_world and "distance" in w.functions and "wear" not in w.functions


def test_default_decision_kinds_follow_the_wrappers() -> None:
    w = world()
    # sample-place (from_gen_fn, free): continuous; hooks (from_list_fn, free): discrete; reach (from_fn):
    # a transition even if it were free; tests: transitions
    assert w.decisions == {"sample-place": "continuous", "hooks": "discrete"}
    pkg = load("examples.sorting2d")
    fns = {**w.streams, "sample-place": from_fn(lambda o, b: None)}
    assert "sample-place" not in decision_kinds(pkg, _parsed(pkg), fns)


def _parsed(pkg):
    from services.planner.pddl.reader import parse_stream_file

    return parse_stream_file(pkg.stream_text).streams


# ---- Python problems --------------------------------------------------------------------------------------
def test_a_python_problem_becomes_pddl_text_and_values() -> None:
    pkg = load("examples.sorting2d")
    text, values = python_problem(pkg, "crowded")
    assert "(:objects conf1 floor red p1 pose1 p2 pose2)" in text and "(AtPose p1 pose1)" in text
    assert "(:goal (Sorted p1 red))" in text and "(= (total-cost) 0)" in text
    assert values["p1"] == "P1" and values["pose1"] == [-4.0, 0.0] and values["bins"]["red"] == [4.0, 6.0]
    same, twin = np.array([1.0, 0.0]), np.array([1.0, 0.0])
    init = [("Parcel", "P1"), ("Pose", "P1", same), ("AtPose", "P1", same), ("Pose", "P1", twin)]
    text, values = to_pddl(pkg, "ids", init, Exists(["?p"], ("AtPose", "P1", "?p")))
    # PDDLStream's objects: one per array (the same array twice is one object, an equal one another)
    assert "(Pose p1 pose1)" in text and "(AtPose p1 pose1)" in text and "(Pose p1 pose2)" in text
    assert "(:goal (exists (?p) (AtPose p1 ?p)))" in text
    with pytest.raises(PackageError, match=r"init\[0\] is 'Parcel'; a fact is a tuple"):
        to_pddl(pkg, "bad", ["Parcel"], ("Free",))
    with pytest.raises(PackageError, match="the variable \\?q is not bound"):
        to_pddl(pkg, "bad", [], ("AtConf", "?q"))
    with pytest.raises(PackageError, match="has no problem 'nope' in PROBLEMS \\(it has: single, crowded"):
        python_problem(pkg, "nope")


def test_eager_tests_run_before_planning_and_optimistic_values_from_opt_fn() -> None:
    from services.coordinator.problem import JobInputError, prepare_package
    from services.planner.skeletons import top_k_skeletons

    job = prepare_package("examples.sorting2d", None, {}, problem_name="single")
    task = job.symbolic
    # test-inside (eager, p_success=0): evaluated on the initial pose, never assumed on sampled ones
    assert ("inside", "p1", "pose1", "floor") in task.problem.init
    assert ("test-inside", ("p1", "pose1", "red")) in task.settled and task.concrete_only == {"test-inside"}
    result = top_k_skeletons(task, k=1, planner="kstar")
    first = result.skeletons[0]
    assert "test-inside" not in [getattr(s, "stream", None) for s in first.steps]
    assert first.cost == pytest.approx(4.0)  # two travels at opt_fn's MOVE_COST, a lift and a drop
    job = prepare_package("examples.sorting2d", None, {}, problem_name="single", optimistic={"Distance": 3})
    assert top_k_skeletons(job.symbolic, k=1, planner="kstar").skeletons[0].cost == pytest.approx(8.0)
    with pytest.raises(JobInputError, match="optimistic value 'speed': the task declares no such function"):
        prepare_package("examples.sorting2d", None, {}, problem_name="single", optimistic={"speed": 1})


# ---- checks at load ---------------------------------------------------------------------------------------
def _package(root: Path, name: str, body: str) -> Path:
    return write_package(root, name, SORTING, body)


BASE = """
from examples.sorting2d import make_world, PROBLEMS, NUMPY
from examples.sorting2d.run import stream_map, STREAM_INFO
from domains.pddlstream import from_fn, from_gen_fn, from_test, StreamInfo
DOMAIN_PDDL, STREAM_PDDL = "domain.pddl", "stream.pddl"
WORLD = {"widths": {"P1": 1.0, "P2": 1.5}, "bins": {"floor": (-8, 8), "red": (4, 6)}, "rail": (-9, 9)}
STREAMS = stream_map(WORLD)
"""


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("del STREAMS['reach']\n", "STREAMS has no function for reach (declared in stream.pddl)"),
        ("STREAMS['teleport'] = STREAMS['reach']\n", "STREAMS names teleport, which stream.pddl does not"),
        (
            "STREAMS['reach'] = from_fn(lambda o, p: (p,))\n",
            "STREAMS['reach'] takes (o, p) but reach's :inputs are 3 value(s) (?o ?p ?h)",
        ),
        ("STREAMS['reach'] = from_test(lambda o, p, h: True)\n", "STREAMS['reach'] is from_test, but"),
        ("STREAMS['test-clear'] = from_fn(lambda *a: ())\n", "wrap its function with from_test"),
        ("del STREAMS['distance']\n", "FUNCTIONS has no implementation of (:function (distance ...))"),
        (
            "STREAM_INFO = {'gurobi': StreamInfo(eager=True)}\n",
            "STREAM_INFO names 'gurobi', which stream.pddl",
        ),
        ("STREAM_INFO = {'reach': StreamInfo(eager=True)}\n", "is eager, which applies to test streams"),
        ("STREAM_INFO = {'reach': StreamInfo(p_success=2)}\n", "p_success is 2; give a number in [0, 1]"),
        ("EVAL_TIMEOUT_S = 0\n", "EVAL_TIMEOUT_S must be a positive number"),
    ],
)
def test_a_package_whose_pddl_and_streams_disagree_is_refused_at_load(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, body: str, message: str
) -> None:
    name = f"disagree{abs(hash(body)) % 10**8}"
    monkeypatch.syspath_prepend(str(_package(tmp_path, name, BASE + body)))
    with pytest.raises(PackageError) as caught:
        load(name)
    assert message in str(caught.value) and name in str(caught.value)


def test_a_declared_function_no_action_uses_may_be_left_out(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(_package(tmp_path, "nowear", BASE)))
    assert "wear" not in load("nowear").functions  # (:function (Wear ?t)) of stream.pddl: no cost uses it


# ---- bad input through the CLI ----------------------------------------------------------------------------
def test_a_stream_that_hangs_is_cut_at_its_timeout_naming_it(tmp_path: Path) -> None:
    body = BASE + textwrap.dedent("""\
        EVAL_TIMEOUT_S = 0.5

        def travel_forever(q1, q2):
            while True:
                q1 = q1 + 0.0
        STREAMS['plan-travel'] = from_fn(travel_forever)
        """)
    root = _package(tmp_path, "hangs", body)
    for extra in ((), ("--workers", "1")):  # in process, and on a worker process
        res = etamp(
            "plan", "--package", "hangs", "--problem-name", "single", "--json", *extra, pythonpath=root
        )
        assert res.returncode == 1, res.stdout[-2000:] + res.stderr[-2000:]
        outcome = json.loads(res.stdout)
        assert (
            "stream 'plan-travel' of domain package 'hangs' did not return within 0.5 s" in outcome["reason"]
        )
        assert outcome["stats"]["search"]["stopped_by"] == "evaluator unavailable"


def test_a_numpy_output_that_is_no_tuple_is_named_as_python_writes_it(tmp_path: Path) -> None:
    body = BASE + "import numpy as np\nSTREAMS['reach'] = from_fn(lambda o, p, h: p + h)\n"
    root = _package(tmp_path, "bare", body)
    res = etamp("plan", "--package", "bare", "--problem-name", "single", "--json", pythonpath=root)
    assert res.returncode == 1
    reason = json.loads(res.stdout)["reason"]
    assert (
        "yielded array([-4." in reason
        and "yield a tuple of its 1 output value(s), e.g. (array([-4." in reason
    )
    assert '"array(' not in reason


def test_cli_problem_names_and_optimistic_values() -> None:
    res = etamp("plan", "--package", "examples.sorting2d", "--problem-name", "nope")
    assert res.returncode == 2 and "has no problem 'nope' in PROBLEMS (it has: single, crowded" in res.stderr
    res = etamp(
        "plan", "--package", "examples.sorting2d", "--problem-name", "single", "--optimistic-value", "x=1"
    )
    assert res.returncode == 2 and "optimistic value 'x': the task declares no such function" in res.stderr
    res = etamp(
        "plan", "--package", "examples.sorting2d", "--problem-name", "single", "--optimistic-value", "d"
    )
    assert res.returncode == 2 and "expected FUNCTION=VALUE" in res.stderr
    assert "Traceback" not in res.stderr


# ---- the example end to end -------------------------------------------------------------------------------
@pytest.mark.parametrize("workers", [0, 1])
def test_the_example_plans_making_room_first_and_its_plan_replays_in_its_world(
    tmp_path: Path, workers
) -> None:
    out = tmp_path / "plan.json"
    res = etamp(
        "plan",
        "--package",
        "examples.sorting2d",
        "--problem-name",
        "crowded",
        "--workers",
        str(workers),
        "--optimistic-value",
        "distance=1",
        "--out",
        str(out),
        "--json",
    )
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    outcome = json.loads(res.stdout)
    if workers:
        assert outcome["stats"]["workers"]["completed"] > 0  # evaluated by the worker process
    plan = json.loads(out.read_text())
    assert [a["symbols"][0] for a in plan["actions"] if a["name"] == "lift"] == ["p2", "p1"]  # p2 fills red
    drop = [a for a in plan["actions"] if a["name"] == "drop"][-1]
    assert 4.0 + 0.5 <= drop["values"]["p"][0] <= 6.0 - 0.5  # p1 (1 wide) inside red
    res = etamp("validate", str(out))  # replayed with the world it was made in (its bins and widths)
    assert res.returncode == 0 and res.stdout.startswith("VALID"), res.stdout + res.stderr
    bad = json.loads(out.read_text())
    drops = [a for a in bad["actions"] if a["name"] == "drop"]
    first, last = drops[0], drops[-1]
    last["values"]["p"] = last["args"][1] = first["values"]["p"]  # p1 dropped onto p2
    issues = replay(bad)
    assert any('(not (blocked "P1" [' in i for i in issues)  # the test-clear it rests on, in the plan's world
    assert "the goal does not hold at the end: (sorted p1 red) is false" in issues


def test_a_problem_without_a_plan_fails_naming_the_stream() -> None:
    res = etamp(
        "plan", "--package", "examples.sorting2d", "--problem-name", "out_of_reach", "--budget", "5", "--json"
    )
    assert res.returncode == 1
    assert "plan-travel" in json.loads(res.stdout)["reason"]


def test_a_decision_whose_generator_ran_out_names_decisions(tmp_path: Path, monkeypatch) -> None:
    body = BASE + textwrap.dedent("""\
        def one_place(o, b):
            yield (np.array([-4.0, 0.0]),)  # a plain generator with one output: by default a decision
        import numpy as np
        STREAMS['sample-place'] = one_place
        """)
    monkeypatch.syspath_prepend(str(_package(tmp_path, "oneplace", body)))
    text, values = python_problem(load("oneplace"), "single")
    w = PackageWorld({"package": "oneplace", "problem": text, "values": values})
    assert w.decisions["sample-place"] == "continuous"
    assert w.evaluate(request("sample-place", "P1", "floor")).ok
    again = w.evaluate(request("sample-place", "P1", "floor", index=1))
    assert not again.ok and not again.certain
    assert "sample-place has no output past its first 1" in again.reason
    assert "DECISIONS['sample-place'] = 'discrete'" in again.reason


def test_validate_replays_tests_that_take_the_world(tmp_path: Path) -> None:
    # the test streams read the problem's data from world= (make_world), as a port of PDDLStream's closures
    body = BASE + textwrap.dedent("""\
        from examples.sorting2d.primitives import parcel_interval

        def inside(o, p, b, world):
            lo, hi = parcel_interval(world["widths"][o], p)
            return world["bins"][b][0] <= lo and hi <= world["bins"][b][1]

        def clear(o1, p1, o2, p2, world):
            a, b = parcel_interval(world["widths"][o1], p1), parcel_interval(world["widths"][o2], p2)
            return o1 == o2 or not (a[0] < b[1] and b[0] < a[1])

        STREAMS['test-inside'] = from_test(inside)
        STREAMS['test-clear'] = from_test(clear)
        """)
    root = _package(tmp_path, "worldtests", body)
    out = tmp_path / "plan.json"
    res = etamp(
        "plan", "--package", "worldtests", "--problem-name", "crowded", "--out", str(out), pythonpath=root
    )
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    res = etamp("validate", str(out), pythonpath=root)
    assert res.returncode == 0 and res.stdout.startswith("VALID"), res.stdout + res.stderr
