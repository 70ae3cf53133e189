"""PDDLStream's semantics in the skeleton stage, one small domain per pattern (tests/planner/fixtures/),
each with the exact stream steps of its top skeleton. Real planners throughout: K* where SymK's top-k
search cannot stop (these domains have fewer than k plans, or reversible moves; see the notes in the
issue-13 report), SymK where it can."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.planner.skeleton import ActionStep, StreamStep
from services.planner.skeletons import SymbolicTask, top_k_skeletons
from services.planner.skeletons.costs import CostError

FIXTURES = Path(__file__).parent / "fixtures"


def load(name: str, problem: str = "problem.pddl") -> SymbolicTask:
    d = FIXTURES / name
    return SymbolicTask.from_files(d / "domain.pddl", d / "stream.pddl", d / problem)


def streams_of(sk) -> list[StreamStep]:
    return list(sk.streams)


def test_tests_behind_negated_derived_predicates_are_scheduled_per_state():
    # reach/carry need (not (UnsafeTraj ?t)), release needs (not (UnsafePose ?b ?p)); the CFree facts behind
    # them are certified by tests, one per block standing somewhere in the state the action is applied in
    result = top_k_skeletons(load("negated_derived"), k=1, planner="kstar")
    assert result.status == "ok"
    assert result.skeletons[0].steps == (
        StreamStep("choose-grasp", ("a",), ("#g1",)),
        StreamStep("solve-ik", ("a", "pa", "#g1"), ("#q1", "#t1")),
        StreamStep("plan-reach", ("home", "#q1"), ("#t2",)),
        StreamStep("check-traj-pose", ("#t2", "a", "pa"), ()),  # both blocks stand while the arm reaches
        StreamStep("check-traj-pose", ("#t2", "b", "pb"), ()),
        ActionStep("reach", ("home", "#q1", "#t2")),
        ActionStep("grasp", ("a", "pa", "#g1", "#q1", "#t1")),
        StreamStep("place-in", ("a", "shelf"), ("#p1",)),
        StreamStep("solve-ik", ("a", "#p1", "#g1"), ("#q2", "#t3")),
        StreamStep("plan-carry", ("#q1", "#q2", "a", "#g1"), ("#t4",)),
        StreamStep("check-traj-pose", ("#t4", "b", "pb"), ()),  # a is in the hand: only b is checked
        ActionStep("carry", ("#q1", "#q2", "a", "#g1", "#t4")),
        StreamStep("check-pose-pose", ("a", "#p1", "b", "pb"), ()),  # not against a itself: (not (= ?b ?b2))
        ActionStep("release", ("a", "#p1", "#g1", "#q2", "#t3")),
    )
    assert result.skeletons[0].cost == 4


def test_symk_gives_the_same_top_skeleton():
    kstar = top_k_skeletons(load("negated_derived"), k=1, planner="kstar")
    symk = top_k_skeletons(load("negated_derived"), k=1, planner="symk")
    assert symk.status == "ok" and symk.skeletons[0].steps == kstar.skeletons[0].steps


@pytest.mark.parametrize("grounder", ["own", "translator"])
def test_forall_imply_preconditions_schedule_their_tests(grounder):
    result = top_k_skeletons(load("forall_imply"), k=2, planner="kstar", grounder=grounder)
    assert result.status == "ok" and [sk.cost for sk in result.skeletons] == [4, 5]
    assert result.skeletons[0].steps == (
        StreamStep("hook-above", ("c1", "p1"), ("#h1",)),
        StreamStep("plan-swing", ("park", "#h1"), ("#w1",)),
        StreamStep("test-swing-clear", ("#w1", "c1", "p1"), ()),  # forall over every standing crate
        StreamStep("test-swing-clear", ("#w1", "c2", "p2"), ()),
        ActionStep("swing", ("park", "#h1", "#w1")),
        ActionStep("hoist", ("c1", "p1", "#h1")),
        StreamStep("find-spot", ("c1", "bay"), ("#p1",)),
        StreamStep("hook-above", ("c1", "#p1"), ("#h2",)),
        StreamStep("plan-swing", ("#h1", "#h2"), ("#w2",)),
        StreamStep("test-swing-clear", ("#w2", "c2", "p2"), ()),  # c1 hangs from the hook now
        ActionStep("swing", ("#h1", "#h2", "#w2")),
        StreamStep("test-spot-clear", ("c1", "#p1", "c2", "p2"), ()),  # imply: only the other crates
        ActionStep("lower", ("c1", "#p1", "#h2")),
    )
    if grounder == "own":
        assert "translator_fallback" not in result.stats  # forall/imply are compiled, not handed over


@pytest.mark.parametrize("grounder", ["own", "translator"])
def test_a_goal_certified_by_a_test_keeps_its_test_and_its_alternatives(grounder):
    result = top_k_skeletons(load("goal_test"), k=3, planner="kstar", grounder=grounder)
    assert result.status == "ok" and len(result.skeletons) == 3
    first, second = result.skeletons[:2]
    # the parcel may already be in the red zone: that is a test, not a free success
    assert first.steps == (StreamStep("test-inside", ("p1", "s0", "red"), ()),) and first.cost == 0
    # and if the test fails, moving the parcel is the next skeleton, with the test of where it ends up last
    assert second.cost == 4
    assert second.steps[-2:] == (
        ActionStep("drop", ("p1", "#s1", "#q2")),
        StreamStep("test-inside", ("p1", "#s1", "red"), ()),
    )
    assert [s.stream for s in streams_of(second)] == [
        "reach-spot",
        "plan-path",
        "sample-spot",
        "reach-spot",
        "plan-path",
        "test-inside",
    ]
    # no plan merely wanders about where the goal already (optimistically) holds
    for sk in result.skeletons[1:]:
        assert sk.actions[-1].action == "drop"


def test_rules_are_streams_without_outputs_that_are_never_steps():
    result = top_k_skeletons(load("rule"), k=1, planner="kstar")
    assert result.status == "ok"
    # (Paintable ?w ?s) and (Motion ?s) come only from rules; the rule over (Dry ?w) brings its test along
    assert result.skeletons[0].steps == (
        StreamStep("sample-stroke", ("north",), ("#s1",)),
        StreamStep("test-dry", ("north",), ()),
        ActionStep("paint", ("north", "#s1")),
    )


def test_without_its_rules_the_painter_is_unsolvable():
    task = load("rule")
    task.streams = [s for s in task.streams if not s.is_rule]
    assert top_k_skeletons(task, k=1, planner="kstar").status == "unsolvable"


def test_costs_from_functions_and_numeric_fluents_order_the_skeletons():
    result = top_k_skeletons(load("costs"), k=6, planner="kstar")
    assert result.status == "ok"
    # fly: launch 3 + optimistic air time 1 + hand-over 1; roads 2 + 2.5 + 1; ...; the direct road 10 + 1
    assert [sk.cost for sk in result.skeletons] == [5, 5.5, 7, 7.5, 9, 11]
    assert result.skeletons[0].steps == (
        StreamStep("plan-flight", ("depot", "customer"), ("#f1",)),
        ActionStep("fly", ("depot", "customer", "#f1")),
        ActionStep("deliver", ("customer",)),
    )
    assert result.skeletons[1].steps == (
        ActionStep("drive", ("depot", "hub")),
        ActionStep("drive", ("hub", "customer")),
        ActionStep("deliver", ("customer",)),
    )


def test_a_declared_optimistic_value_and_supplied_function_values_change_the_order():
    task = load("costs")
    task.costs.optimistic["airtime"] = 5
    costs = [sk.cost for sk in top_k_skeletons(task, k=6, planner="kstar").skeletons]
    assert costs[:2] == [5.5, 9]  # roads through the hub first; flights now 3 + 5 + 1
    # the seam for a domain package's FUNCTIONS: concrete values for terms over original objects that the
    # problem does not give
    d = FIXTURES / "costs"
    text = (d / "problem.pddl").read_text().replace("(= (RoadCost depot customer) 10)", "")
    task = SymbolicTask.from_texts((d / "domain.pddl").read_text(), (d / "stream.pddl").read_text(), text)
    task.costs.values = lambda name, args: {("roadcost", ("depot", "customer")): 0.25}.get((name, args))
    result = top_k_skeletons(task, k=1, planner="kstar")
    assert result.skeletons[0].cost == 1.25 and result.skeletons[0].actions[0].args == ("depot", "customer")


def test_costs_agree_between_our_grounding_and_the_translator():
    own = top_k_skeletons(load("costs"), k=6, planner="kstar", grounder="own")
    fd = top_k_skeletons(load("costs"), k=6, planner="kstar", grounder="translator")
    assert [(sk.cost, sk.steps) for sk in own.skeletons] == [(sk.cost, sk.steps) for sk in fd.skeletons]


def test_a_cost_without_a_value_is_an_input_error():
    text = (FIXTURES / "costs" / "problem.pddl").read_text().replace("(= (RoadCost hub customer) 2.5)", "")
    d = FIXTURES / "costs"
    task = SymbolicTask.from_texts((d / "domain.pddl").read_text(), (d / "stream.pddl").read_text(), text)
    with pytest.raises(
        CostError, match=r"\(roadcost hub customer\) has no value; give it in the problem's :init"
    ):
        top_k_skeletons(task, k=1, planner="kstar")


def test_moves_to_the_same_configuration_are_filtered():
    result = top_k_skeletons(load("self_moves"), k=10, planner="kstar")
    assert result.status == "ok" and result.skeletons
    assert result.skeletons[0].steps == (
        StreamStep("grip-config", ("t1", "p0"), ("#q1",)),
        StreamStep("plan-transit", ("q0", "#q1"), ("#t1",)),
        ActionStep("travel", ("q0", "#q1", "#t1")),
        ActionStep("grab", ("t1", "p0", "#q1")),
        StreamStep("slot-in", ("t1", "centrifuge"), ("#p1",)),
        StreamStep("grip-config", ("t1", "#p1"), ("#q2",)),
        StreamStep("plan-carry", ("#q1", "#q2", "t1"), ("#t2",)),
        ActionStep("haul", ("#q1", "#q2", "t1", "#t2")),
        ActionStep("put", ("t1", "#p1", "#q2")),
    )
    for sk in result.skeletons:
        assert not [a for a in sk.actions if a.action in ("travel", "haul") and a.args[0] == a.args[1]], sk
