"""services.planner.plan: the skeleton stage and the search in one call, on the toy family (real SymK/K*
and the toy's streams in this process), agreeing with the explicit API it stands beside."""

from __future__ import annotations

import threading

import pytest

from domains.toy.model import ToyModel, check_plan
from domains.toy.problem import make_world, pddl_texts
from domains.toy.streams import make_evaluate
from services.planner import plan
from services.planner.facade import start_skeletons
from services.planner.in_process import InProcessEvaluator
from services.planner.search import Search, SearchConfig
from services.planner.skeletons import SymbolicTask

BUDGET_S = 20.0  # generous: the search stops at its first plan (about a second on a quiet machine)


def _toy(bodies: int):
    world = make_world(bodies)
    task = SymbolicTask.from_texts(*pddl_texts(world), name=f"toy-{bodies}")
    return world, task, ToyModel(world), InProcessEvaluator(make_evaluate(world))


def test_plan_solves_the_blocked_toy_task_with_its_skeleton_and_the_stage_that_made_it():
    world, task, model, evaluator = _toy(2)
    with evaluator:
        result = plan(task, model, evaluator, k=10, budget_s=BUDGET_S, seed=0)
    assert result.status == "succeeded", result.reason
    assert check_plan(world, result.plan.actions) == []
    picked = [args[0] for name, args in result.plan.actions if name == "pick"]
    assert picked[0] == "body2" and picked[-1] == "body1"  # the blocker moves first
    assert result.skeleton is result.searched[result.plan.skeleton_index]
    assert [a.action for a in result.skeleton.actions] == [name for name, _ in result.plan.actions]
    assert len(result.searched) == result.stats["skeletons_tried"] == len(result.skeletons)
    stage = result.skeleton_stage
    assert stage["planner"] in ("kstar", "symk", "greedy") and stage["first_skeleton_s"] > 0
    assert stage["produced"] >= len(result.searched) and stage["requests"][0]["kind"] == "first"


def test_plan_is_the_explicit_api_in_one_call():
    """The same seed gives the same plan through plan() and through the producer and Search by hand."""
    _world, task, model, evaluator = _toy(2)
    with evaluator:
        facade = plan(task, model, evaluator, k=10, budget_s=BUDGET_S, seed=3)
    _world, task, model, evaluator = _toy(2)
    producer = start_skeletons(task, model, k=10, budget_s=BUDGET_S)
    try:
        with evaluator:
            explicit = Search(producer, model, evaluator, SearchConfig(budget_s=BUDGET_S, seed=3)).run()
    finally:
        producer.close()
    assert facade.status == explicit.status == "succeeded"
    assert facade.plan.actions == explicit.plan.actions and facade.cost == explicit.cost


def test_a_given_producer_is_used_and_closed():
    _world, task, model, evaluator = _toy(1)
    producer = start_skeletons(task, model, k=5, budget_s=BUDGET_S)
    with evaluator:
        result = plan(task, model, evaluator, budget_s=BUDGET_S, skeletons=producer)
    assert result.status == "succeeded" and result.skeleton_stage["produced"] == producer.produced
    batch = producer.take(producer.request("more"), timeout=1.0)
    assert batch is None or batch.status == "closed"  # a closed producer plans nothing more


def test_the_first_skeleton_is_planned_before_the_search_asks_for_it():
    """start_skeletons asks for the first skeleton at once (it plans while the caller builds its evaluator);
    the search's first request is that one, and the search finds what it finds without it."""
    _world, task, model, evaluator = _toy(2)
    producer = start_skeletons(task, model, k=10, budget_s=BUDGET_S)
    rid = producer._asked_first
    assert rid is not None
    for _ in range(200):  # no one has asked yet: the producer is on it (or done)
        if rid in producer._results:
            break
        threading.Event().wait(0.05)
    assert rid in producer._results and producer.stats["first_skeleton_s"] > 0
    try:
        with evaluator:
            result = Search(producer, model, evaluator, SearchConfig(budget_s=BUDGET_S, seed=3)).run()
    finally:
        producer.close()
    assert producer._asked_first is None and result.stats["skeletons_received"] >= 1
    _world, task, model, evaluator = _toy(2)
    with evaluator:
        again = plan(task, model, evaluator, k=10, budget_s=BUDGET_S, seed=3)
    assert result.status == again.status == "succeeded" and result.plan.actions == again.plan.actions


def test_bad_arguments_are_refused_before_anything_starts():
    _world, task, model, evaluator = _toy(1)
    before = {t.ident for t in threading.enumerate()}
    with pytest.raises(ValueError, match="budget_s must be > 0"):
        plan(task, model, evaluator, budget_s=0.0)
    with pytest.raises(ValueError, match="stop must be one of"):
        plan(task, model, evaluator, budget_s=1.0, stop="never")
    with pytest.raises(ValueError, match="k must be at least 1"):
        plan(task, model, evaluator, budget_s=1.0, k=0)
    with pytest.raises(ValueError, match="unknown planner"):
        plan(task, model, evaluator, budget_s=1.0, planner="fastest")
    assert {t.ident for t in threading.enumerate()} <= before


def test_a_cancelled_plan_says_so():
    _world, task, model, evaluator = _toy(2)
    cancel = threading.Event()
    cancel.set()
    with evaluator:
        result = plan(task, model, evaluator, budget_s=BUDGET_S, cancel=cancel)
    assert result.status == "cancelled" and result.plan is None and result.skeleton is None
