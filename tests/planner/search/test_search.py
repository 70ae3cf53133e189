"""The PW-UCT search on the toy family, with hand-written skeletons (Table III's plans)."""

from __future__ import annotations

import json
import math
import threading

import pytest

from domains.toy.in_process import toy
from domains.toy.model import check_plan
from domains.toy.skeletons import plan, two_body_skeletons
from services.planner.search import Search, SearchConfig, search
from services.planner.search.tree import DECISION, ROOT, TRANSITION
from tests.planner.search.search_support import walk


def test_one_body_is_solved_with_a_valid_plan():
    world, model, ev = toy(1)
    result = search([plan(("body1", "region2"))], model, ev, SearchConfig(budget_s=2))
    assert result.status == "succeeded", result.reason
    assert check_plan(world, result.plan.actions) == []
    assert result.cost == pytest.approx(sum(s.cost for s in result.plan.steps))
    assert result.reward > 1.0 and result.best_over_time[0][1] == result.cost
    json.dumps(result.to_json())


def test_blocked_two_body_task_needs_more_than_the_best_skeleton():
    """The paper's central claim: with k=1 the blocker makes the task unsolvable, with more it is solved."""
    _world, model, ev = toy(2)
    one = search(two_body_skeletons()[:1], model, ev, SearchConfig(budget_s=1.0))
    assert one.status == "failed"
    assert "inverse-kinematics" in one.reason and "blocked by body2" in one.reason
    report = one.skeletons[0]
    assert report.top_stream == "inverse-kinematics" and "blocked by body2" in report.top_reason
    assert report.deepest == 1 and report.decisions == 2 and not report.solved
    failed = json.loads(json.dumps(one.to_json()))
    assert failed["plan"] is None and failed["skeletons"][0]["top_stream"] == "inverse-kinematics"

    world, model, ev = toy(2)
    many = search(two_body_skeletons(), model, ev, SearchConfig(budget_s=1.0))
    assert many.status == "succeeded", many.reason
    assert many.plan.skeleton_index in (3, 4)  # a plan that moves body2 out of the way first
    assert [a for a, _ in many.plan.actions][:2] == ["move_free", "pick"]
    assert many.plan.actions[1][1][0] == "body2"
    assert check_plan(world, many.plan.actions) == []


def test_root_widening_follows_floor_m_alpha_and_pulls_skeletons_lazily():
    pulled = []

    def skeletons():
        for i in range(200):
            pulled.append(i)
            yield plan(("body1", "region2"), index=i)  # all infeasible in the blocked world

    _world, model, ev = toy(2)
    # the root, decisions and transitions each follow their own exponent (Alg. 8 uses one for all)
    for alpha, alpha_root, alpha_t, iters in (
        (0.5, 0.5, 0.5, 150),
        (0.3, 0.3, 0.3, 400),
        (0.5, 0.7, 0.3, 150),
    ):
        pulled.clear()
        config = SearchConfig(
            alpha=alpha, alpha_root=alpha_root, alpha_transition=alpha_t, max_iterations=iters, budget_s=60
        )
        s = Search(skeletons(), model, ev, config)
        s.run()
        assert s.root.visits == iters
        # the root's count is its work: playouts that evaluated something new and made no skeleton deeper
        # (see services/planner/search/admission.py); closed or dead skeletons make room for new ones
        work = s.root_work
        assert work.work + work.deeper + work.idle == iters and work.work > 0
        live = [c for c in s.root.children if not c.closed and c.entry.dead is None]
        assert len(live) == max(1, math.floor(work.work**alpha_root))
        assert len(pulled) <= len(s.root.children) + 1  # at most one skeleton read ahead
        for node in walk(s.root):
            segment = node.entry.segments[node.seg] if node.entry else None
            continuous = node.kind == DECISION and segment.steps[0].stream == "sample-pose"
            stochastic = node.kind == TRANSITION and segment.streams
            # floor(M^alpha) children, fewer only where no new child can differ (saturated)
            if continuous:
                assert _pw_law(node, alpha), node.id
            if stochastic:
                assert _pw_law(node, alpha_t), node.id


def _pw_law(node, alpha):
    limit = math.floor(node.visits**alpha)
    return len(node.children) == limit or (node.saturated and len(node.children) < limit)


def test_discrete_choices_are_exhausted_and_never_repeated():
    _world, model, ev = toy(2)
    s = Search(two_body_skeletons()[:1], model, ev, SearchConfig(max_iterations=300, budget_s=10))
    result = s.run()
    assert result.status == "failed"
    grasps = [
        n
        for n in walk(s.root)
        if n.kind == DECISION and n.entry.segments[n.seg].steps[0].stream == "sample-grasp"
    ]
    assert grasps
    for node in grasps:
        decisions = [tuple(c.decision) for c in node.children]
        assert sorted(decisions) == [("side",), ("top",)]  # both tried, each once, despite many visits
        assert node.visits > 100


def test_same_seed_one_in_flight_gives_the_identical_plan():
    runs = []
    for _ in range(2):
        _world, model, ev = toy(2)
        r = search(two_body_skeletons(), model, ev, SearchConfig(budget_s=5, seed=3, in_flight=1))
        runs.append(json.dumps(r.plan.to_json(), sort_keys=True))
    assert runs[0] == runs[1]
    _world, model, ev = toy(2)
    budgeted = [
        search(
            two_body_skeletons(),
            model,
            ev,
            SearchConfig(budget_s=60, seed=3, stop="budget", max_iterations=3000),
        )
        for _ in range(2)
    ]
    assert budgeted[0].plan.to_json() == budgeted[1].plan.to_json()
    assert [c for _, c in budgeted[0].best_over_time] == [c for _, c in budgeted[1].best_over_time]


@pytest.mark.parametrize("in_flight", [4, 16])
def test_many_in_flight_on_a_thread_pool_still_gives_a_valid_plan(in_flight):
    world, model, ev = toy(2, workers=4)
    with ev:
        result = search(
            two_body_skeletons(), model, ev, SearchConfig(budget_s=5, in_flight=in_flight, seed=1)
        )
    assert result.status == "succeeded", result.reason
    assert check_plan(world, result.plan.actions) == []
    assert result.stats["in_flight"] == in_flight


def test_in_flight_zero_means_the_evaluator_capacity():
    _world, model, ev = toy(2, workers=3)
    with ev:
        result = search(two_body_skeletons(), model, ev, SearchConfig(budget_s=5, in_flight=0))
    assert result.stats["in_flight"] == 3 and result.status == "succeeded"


def test_budget_mode_is_no_worse_than_first_and_improves_over_time():
    _world, model, ev = toy(2)
    first = search(two_body_skeletons(), model, ev, SearchConfig(budget_s=5, seed=2))
    world, model, ev = toy(2)
    anytime = search(two_body_skeletons(), model, ev, SearchConfig(budget_s=1.0, seed=2, stop="budget"))
    assert anytime.status == "succeeded"
    assert anytime.cost <= first.cost
    costs = [c for _, c in anytime.best_over_time]
    assert costs[0] == first.cost and costs == sorted(costs, reverse=True) and costs[-1] == anytime.cost
    assert check_plan(world, anytime.plan.actions) == []


def test_a_skeleton_sharing_a_prefix_reuses_the_cached_results():
    # plan1 (body1 -> region2) and plan3 (body1 -> region2, then body2 -> region2) share their first
    # transfer: once the root admits plan3, its first IK is the very request plan1 already made
    skeletons = [two_body_skeletons()[0], two_body_skeletons()[2]]
    for iterations in (2, 5, 10, 20, 50, 100, 200, 400, 1000):
        _world, model, ev = toy(2)
        s = Search(skeletons, model, ev, SearchConfig(max_iterations=iterations, budget_s=10, alpha_root=0.5))
        s.run()
        if len(s.root.children) == 2:
            break
    assert len(s.root.children) == 2
    assert s.cache.hits >= 1  # its first playout began with a cached IK
    assert ev.submitted == len(s.cache)  # nothing was evaluated twice


def test_cancel_stops_the_search_and_says_so():
    cancel = threading.Event()

    class StopAfter:
        def on_iteration(self, iteration, stats):
            if iteration >= 10:
                cancel.set()

    _world, model, ev = toy(2)
    result = search(
        two_body_skeletons()[:1], model, ev, SearchConfig(budget_s=10), observer=StopAfter(), cancel=cancel
    )
    assert result.status == "cancelled" and result.stats["iterations"] == 10


def test_no_skeletons_fails_at_once_with_a_reason():
    _world, model, ev = toy(1)
    result = search(iter(()), model, ev, SearchConfig(budget_s=10))
    assert result.status == "failed" and "no skeleton" in result.reason and result.stats["elapsed_s"] < 1


def test_observer_sees_a_consistent_tree_and_a_broken_observer_does_not_break_the_search():
    added, improved, skeletons = {}, [], []

    class Recorder:
        def on_node_added(self, node_id, parent_id, kind, label):
            assert node_id not in added and (parent_id is None or parent_id in added)
            added[node_id] = kind

        def on_skeleton_added(self, index, skeleton):
            skeletons.append(index)

        def on_improved(self, cost, plan):
            improved.append(cost)

        def on_visit(self, node_id, visits, value):
            raise RuntimeError("observer bug")

    _world, model, ev = toy(2)
    s = Search(two_body_skeletons(), model, ev, SearchConfig(budget_s=5), observer=Recorder())
    result = s.run()
    assert result.status == "succeeded"
    assert added[0] == ROOT and len(added) == result.stats["tree_nodes"] == s.nodes
    assert skeletons == list(range(len(s.root.children))) and improved == [result.cost]


def test_node_limit_stops_the_search_with_its_best_plan():
    world, model, ev = toy(2)
    result = search(two_body_skeletons(), model, ev, SearchConfig(budget_s=10, stop="budget", max_nodes=400))
    assert result.stats["stopped_by"] == "node limit" and 400 <= result.stats["tree_nodes"] < 420
    assert result.status == "succeeded" and check_plan(world, result.plan.actions) == []


def test_bad_config_names_the_field():
    _world, model, ev = toy(1)
    with pytest.raises(ValueError, match="alpha must be in"):
        search([], model, ev, SearchConfig(alpha=1.5))
    with pytest.raises(ValueError, match="stop must be one of"):
        search([], model, ev, SearchConfig(stop="never"))


def test_slow_workers_many_in_flight_keep_the_tree_laws():
    """Playouts wait on a slow pool: virtual loss spreads them, creations in flight are never duplicated."""
    import time as _time

    from domains.toy.streams import make_evaluate
    from services.planner.in_process import InProcessEvaluator

    world, model, _ = toy(2)
    evaluate = make_evaluate(world)

    def slow(request):
        _time.sleep(0.001)
        return evaluate(request)

    with InProcessEvaluator(slow, workers=4) as ev:
        s = Search(
            two_body_skeletons(), model, ev, SearchConfig(budget_s=1.0, stop="budget", in_flight=8, seed=5)
        )
        result = s.run()
    assert result.status == "succeeded" and check_plan(world, result.plan.actions) == []
    assert result.stats["stalls"] > 0  # some playouts found every child still in creation and waited
    for node in walk(s.root):
        assert node.pending == 0
        if node.kind == DECISION and node.entry.segments[node.seg].steps[0].stream == "sample-grasp":
            decisions = [tuple(c.decision) for c in node.children if c.decision is not None]
            assert len(decisions) == len(set(decisions))
        elif node.kind in (DECISION, TRANSITION) and node.entry.segments[node.seg].streams:
            assert len(node.children) <= math.floor(node.visits**0.5)


def test_one_in_flight_is_deterministic_whatever_the_evaluator():
    plans = []
    for workers in (0, 2):
        _world, model, ev = toy(2, workers=workers)
        with ev:
            r = search(two_body_skeletons(), model, ev, SearchConfig(budget_s=5, seed=9, in_flight=1))
        plans.append(r.plan.to_json())
    assert plans[0] == plans[1]


def test_a_malformed_skeleton_fails_with_its_reason_and_the_next_one_is_still_searched():
    from services.planner.skeleton import ActionStep, Skeleton

    broken = Skeleton((ActionStep("move_free", ("q0", "#nowhere", "#t")),), 1.0, 0)
    _world, model, ev = toy(1)
    result = search([broken, plan(("body1", "region2"), index=1)], model, ev, SearchConfig(budget_s=2))
    assert result.status == "succeeded" and result.plan.skeleton_index == 1
    assert result.skeletons[0].top_stream == "skeleton" and "#nowhere" in result.skeletons[0].top_reason


def test_an_empty_discrete_output_space_fails_the_branch_without_spinning():
    class NoGrasps(type(toy(1)[1])):
        def discrete_choices(self, stream, inputs, state):
            return []

    world, _model, ev = toy(1)
    result = search([plan(("body1", "region2"))], NoGrasps(world), ev, SearchConfig(budget_s=30))
    # the branch closes at its one failure, and with no other skeleton the search ends at once
    assert result.status == "failed" and result.stats["stopped_by"] == "exhausted"
    assert result.skeletons[0].top_stream == "sample-grasp" and result.skeletons[0].top_reason == "no choices"
    assert result.stats["iterations"] == 1 and result.stats["tree_nodes"] == 4  # root, T0, decision, failure
