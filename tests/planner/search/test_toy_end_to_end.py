"""Skeletons from the real skeleton stage (SymK top-k on domains/toy's PDDL), searched to concrete plans."""

from __future__ import annotations

import pytest

from domains.toy.in_process import toy
from domains.toy.model import check_plan
from domains.toy.problem import make_world, pddl_texts
from services.planner.search import Search, SearchConfig, search
from services.planner.skeletons import SymbolicTask, top_k_skeletons

BUDGET_S = 1.5


@pytest.fixture(scope="module")
def skeletons():
    """Top-k skeletons per (bodies, k), computed once for the module."""
    cache = {}

    def get(bodies: int, k: int):
        if (bodies, k) not in cache:
            task = SymbolicTask.from_texts(*pddl_texts(make_world(bodies)), name=f"toy-{bodies}")
            result = top_k_skeletons(task, k=k)
            assert result.status == "ok", result.message
            cache[bodies, k] = result.skeletons
        return cache[bodies, k]

    return get


def test_one_body_from_real_skeletons(skeletons):
    world, model, ev = toy(1)
    result = search(skeletons(1, 50), model, ev, SearchConfig(budget_s=BUDGET_S))
    assert result.status == "succeeded" and result.plan.skeleton_index == 0
    assert check_plan(world, result.plan.actions) == []


def test_blocked_two_body_task_is_solved_with_k50_and_not_with_k1(skeletons):
    assert len(skeletons(2, 1)) == 1 and len(skeletons(2, 50)) > 5  # the loop-free plan space is small
    world, model, ev = toy(2)
    one = search(skeletons(2, 1), model, ev, SearchConfig(budget_s=BUDGET_S))
    assert one.status == "failed" and one.stats["stopped_by"] == "budget"
    assert (
        one.skeletons[0].top_stream == "inverse-kinematics"
        and "blocked by body2" in one.skeletons[0].top_reason
    )

    world, model, ev = toy(2)
    many = search(iter(skeletons(2, 50)), model, ev, SearchConfig(budget_s=BUDGET_S))
    assert many.status == "succeeded", many.reason
    assert check_plan(world, many.plan.actions) == []
    picked = [args[0] for name, args in many.plan.actions if name == "pick"]
    assert picked[0] == "body2" and picked[-1] == "body1"  # the blocker moves first (Fig. 1b)
    assert many.stats["skeletons_tried"] < len(skeletons(2, 50))  # widening admitted only what it needed


def test_budget_mode_on_real_skeletons_is_no_worse_than_first(skeletons):
    world, model, ev = toy(2)
    first = search(skeletons(2, 50), model, ev, SearchConfig(budget_s=BUDGET_S, seed=4))
    world, model, ev = toy(2)
    anytime = search(skeletons(2, 50), model, ev, SearchConfig(budget_s=BUDGET_S, seed=4, stop="budget"))
    assert first.status == anytime.status == "succeeded"
    assert anytime.best_over_time[0][1] == first.cost  # one in flight: the same first plan ...
    assert anytime.cost <= first.cost  # ... then only improvements
    assert check_plan(world, anytime.plan.actions) == []


def test_many_in_flight_on_real_skeletons_gives_a_valid_plan(skeletons):
    world, model, ev = toy(2, workers=4)
    with ev:
        result = search(
            skeletons(2, 50), model, ev, SearchConfig(budget_s=BUDGET_S, stop="budget", in_flight=8)
        )
    assert result.status == "succeeded" and result.stats["in_flight"] == 8
    assert check_plan(world, result.plan.actions) == []


def test_real_skeletons_sharing_a_prefix_share_evaluations(skeletons):
    # skeleton 0 (body1 straight to region2) and skeleton 1 (the same, then re-placed) share a prefix
    sk = skeletons(2, 50)
    for iterations in (2, 5, 10, 20, 50, 100, 200, 400, 1000):  # until the root admits the second skeleton
        _world, model, ev = toy(2)
        s = Search(sk, model, ev, SearchConfig(max_iterations=iterations, budget_s=10))
        s.run()
        if len(s.root.children) == 2:
            break
    assert len(s.root.children) == 2 and s.cache.hits >= 1
    assert ev.submitted == s.cache.evaluations == len(s.cache)  # nothing evaluated twice
