"""The top-k skeleton stage end to end, with the real SymK and K* planners (no mocks)."""

from __future__ import annotations

from collections import Counter

import pytest

from domains.symbolic import symbolic_task
from services.planner.skeleton import ActionStep, Skeleton, StreamStep
from services.planner.skeletons import SymbolicTask, top_k_skeletons


@pytest.fixture(scope="module")
def transport2():
    return top_k_skeletons(symbolic_task("transport", 2), k=50)


@pytest.fixture(scope="module")
def transport3():
    return top_k_skeletons(symbolic_task("transport", 3), k=30)


def moves(sk: Skeleton) -> list[tuple[str, str]]:
    """(body, region) for every place, in order; the region comes from the pose's sample-pose step."""
    region = {s.outputs[0]: s.inputs[1] for s in sk.streams if s.stream in ("sample-pose", "sample-place")}
    return [(a.args[0], region.get(a.args[1], "initial")) for a in sk.actions if a.action == "place"]


def test_one_body_first_skeleton_has_eq7_shape():
    result = top_k_skeletons(symbolic_task("transport", 1), k=1)
    assert result.status == "ok" and result.level == 3
    assert result.skeletons[0].steps == (
        StreamStep("sample-grasp", ("body1",), ("#g1",)),
        StreamStep("inverse-kinematics", ("body1", "p_body1", "#g1"), ("#q1", "#t1")),
        StreamStep("plan-free-motion", ("q0", "#q1"), ("#t2",)),
        ActionStep("move_free", ("q0", "#q1", "#t2")),
        ActionStep("pick", ("body1", "p_body1", "#g1", "#q1", "#t1")),
        StreamStep("sample-pose", ("body1", "region2"), ("#p1",)),
        StreamStep("inverse-kinematics", ("body1", "#p1", "#g1"), ("#q2", "#t3")),
        StreamStep("plan-holding-motion", ("#q1", "#q2", "body1", "#g1"), ("#t4",)),
        ActionStep("move_holding", ("#q1", "#q2", "body1", "#g1", "#t4")),
        ActionStep("place", ("body1", "#p1", "#g1", "#q2", "#t3")),
    )
    assert result.skeletons[0].cost == 4


def test_every_placeholder_is_produced_before_its_first_consumer(transport2):
    for sk in transport2.skeletons:
        produced: set[str] = set()
        for step in sk.steps:
            used = step.inputs if isinstance(step, StreamStep) else step.args
            assert all(x in produced for x in used if x.startswith("#")), sk
            if isinstance(step, StreamStep):
                assert not produced & set(step.outputs)
                produced |= set(step.outputs)


def test_two_bodies_include_moving_the_blocker_first(transport2):
    shapes = [moves(sk) for sk in transport2.skeletons]
    assert shapes[0] == [("body1", "region2")]  # plan1
    assert [("body2", "region1"), ("body1", "region2")] in shapes  # Table III plan4
    assert [("body2", "region2"), ("body1", "region2")] in shapes  # Table III plan5
    assert [("body1", "region1"), ("body1", "region2")] in shapes  # plan2
    costs = [sk.cost for sk in transport2.skeletons]
    assert costs == sorted(costs) and [sk.index for sk in transport2.skeletons] == list(range(len(costs)))


def test_two_bodies_has_fewer_than_50_loop_free_skeletons_and_says_so(transport2):
    # one optimistic pose per (body, region): the loop-free plan space is finite and fully enumerated
    assert transport2.status == "ok" and 10 <= len(transport2.skeletons) < 50
    assert "only" in transport2.message and "exist" in transport2.message


def test_three_bodies_include_moving_both_blockers(transport3):
    assert len(transport3.skeletons) == 30
    both = [sk for sk in transport3.skeletons if {b for b, _ in moves(sk)[:2]} == {"body2", "body3"}]
    assert both, "no skeleton moves body2 and body3 before body1 within k=30"
    assert moves(both[0])[-1] == ("body1", "region2")


def test_skeletons_are_distinct(transport3):
    assert len({sk.steps for sk in transport3.skeletons}) == len(transport3.skeletons)


def test_duplicates_up_to_renaming_are_removed():
    task = symbolic_task("transport", 1)
    # eq. (8)'s expansion: every stream fires again at every level (#pose12a, #pose12b, ...), so most
    # plans differ only in which copy they use; the planner is asked for more plans, then the level rises
    paper = top_k_skeletons(task, k=3, max_level=4, fresh_per_level=True)
    assert paper.status == "level-limit" and paper.level == 4
    # copies of one stream instance are interchangeable: such plans are recognised before retracing
    assert paper.stats["equivalent"] > 0 and paper.stats["planner_calls"] > 2
    plain = top_k_skeletons(task, k=3)
    assert len(plain.skeletons) == 2  # all that exist: straight to region2, or via region1
    assert [sk.steps for sk in paper.skeletons] == [sk.steps for sk in plain.skeletons]


def test_symk_and_kstar_agree_on_the_costs(transport3):
    kstar = top_k_skeletons(symbolic_task("transport", 3), k=30, planner="kstar")
    assert kstar.status == "ok"
    assert Counter(sk.cost for sk in kstar.skeletons) == Counter(sk.cost for sk in transport3.skeletons)


def test_cook_cleans_before_cooking():
    result = top_k_skeletons(symbolic_task("cook", 2), k=5)
    # (fewer than 5 among the first 40 plans: most are orders of the same independent steps, merged)
    assert result.status == "ok" and 2 <= len(result.skeletons) <= 5
    for sk in result.skeletons:
        acts = [(a.action, a.args[0]) for a in sk.actions]
        for b in ("body1", "body2"):
            assert acts.index(("clean", b)) < acts.index(("cook", b))
        assert ("clean", ("body1", "sink")) in [(a.action, a.args) for a in sk.actions]


def test_regrasp_has_two_picks_of_body1_with_different_grasps():
    result = top_k_skeletons(symbolic_task("regrasp", 1), k=50)
    assert result.status == "ok"
    regrasps = []
    for sk in result.skeletons:
        picks = [a for a in sk.actions if a.action == "pick" and a.args[0] == "body1"]
        if len(picks) == 2 and picks[0].args[2] != picks[1].args[2]:
            regrasps.append(sk)
    assert regrasps
    sk = regrasps[0]
    names = [s.stream if isinstance(s, StreamStep) else s.action for s in sk.steps]
    assert names.count("detect-body") == 2 and names.count("sample-grasp-direction") == 2
    assert names.index("detect-body") < names.index("pick")  # Table IV: detect before picking


UNSOLVABLE_DOMAIN = """(define (domain either)
  (:requirements :strips)
  (:predicates (p) (q) (r))
  (:action a :parameters () :precondition (p) :effect (and (q) (not (p))))
  (:action b :parameters () :precondition (p) :effect (and (r) (not (p)))))"""


def test_unsolvable_goal_relaxed_and_real():
    empty_streams = "(define (stream none))"
    relaxed = SymbolicTask.from_texts(
        UNSOLVABLE_DOMAIN, empty_streams, "(define (problem x) (:domain either) (:init) (:goal (q)))"
    )
    result = top_k_skeletons(relaxed, k=3)
    assert result.status == "unsolvable" and "delete relaxation" in result.message and not result.skeletons
    real = SymbolicTask.from_texts(
        UNSOLVABLE_DOMAIN,
        empty_streams,
        "(define (problem x) (:domain either) (:init (p)) (:goal (and (q) (r))))",
    )
    result = top_k_skeletons(real, k=3)
    assert result.status == "unsolvable" and "planner proved" in result.message


def test_level_limit_and_timeout_are_clear_results():
    task = symbolic_task("transport", 1)
    result = top_k_skeletons(task, k=5, max_level=2)
    assert result.status == "level-limit" and "level 2" in result.message and not result.skeletons
    result = top_k_skeletons(task, k=5, timeout_s=0.01)
    assert result.status == "timeout" and "time" in result.message


def test_bad_arguments():
    task = symbolic_task("transport", 1)
    with pytest.raises(ValueError, match="k must be at least 1"):
        top_k_skeletons(task, k=0)
    with pytest.raises(ValueError, match="unknown planner"):
        top_k_skeletons(task, planner="ff")
    with pytest.raises(KeyError, match="unknown task family"):
        symbolic_task("juggle", 1)


@pytest.mark.parametrize(
    ("family", "bodies", "k"), [("transport", 2, 50), ("cook", 1, 20), ("regrasp", 1, 10)]
)
def test_own_grounding_matches_the_planners_translator(family, bodies, k):
    # the SAS+ task written by services.planner.skeletons.sas must describe the same plans as the PDDL
    # that SymK's own translator grounds
    task = symbolic_task(family, bodies)
    own = top_k_skeletons(task, k=k, planner="kstar", grounder="own")
    fd = top_k_skeletons(task, k=k, planner="kstar", grounder="translator")
    assert "translator_fallback" not in own.stats
    assert [sk.cost for sk in own.skeletons] == [sk.cost for sk in fd.skeletons]
    assert {sk.steps for sk in own.skeletons if sk.cost < own.skeletons[-1].cost} == {
        sk.steps for sk in fd.skeletons if sk.cost < fd.skeletons[-1].cost
    }
