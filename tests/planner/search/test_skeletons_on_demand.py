"""Skeletons on demand (issue 12), on the toy family with the real skeleton producer (real K*/SymK and Fast
Downward's greedy search) and the toy's pure-Python streams: the root grows while the search runs, the
batches escalate past the first one, failures that name their blockers direct the next batch, a certain
failure ends the job at once with its reason, and ``auto`` picks the planner by the first plan's length."""

from __future__ import annotations

import dataclasses

from domains.toy.in_process import toy
from domains.toy.model import ToyModel, check_plan
from domains.toy.problem import make_world, pddl_texts
from domains.toy.skeletons import two_body_skeletons
from domains.toy.streams import make_evaluate
from services.planner.in_process import InProcessEvaluator
from services.planner.search import Search, SearchConfig
from services.planner.skeletons import SymbolicTask
from services.planner.skeletons.producer import GREEDY, SkeletonProducer, choose_planner


def _task(world):
    return SymbolicTask.from_texts(*pddl_texts(world), name=f"toy-{len(world.bodies)}")


def _producer(world, **kw) -> SkeletonProducer:
    return SkeletonProducer(_task(world), fresh_streams=["sample-pose"], budget_s=60, nice=0, **kw).start()


def _run(world, producer, **config) -> tuple[Search, object]:
    model = ToyModel(world)
    ev = InProcessEvaluator(make_evaluate(world))
    s = Search(producer, model, ev, SearchConfig(**{"budget_s": 30, **config}))
    try:
        return s, s.run()
    finally:
        producer.close()


def test_the_search_starts_on_the_first_skeleton_and_the_root_grows_as_batches_arrive():
    world = make_world(2)
    s, result = _run(world, _producer(world, k=4))
    assert result.status == "succeeded", result.reason
    assert check_plan(world, result.plan.actions) == []
    kinds = [r["kind"] for r in s.source_log]
    assert kinds[0] == "first" and s.source_log[0]["skeletons"] == 1  # one skeleton is enough to start
    assert len(s.source_log) >= 2 and s.stats()["skeletons_received"] > 1  # more came while it searched
    assert result.stats["skeletons_tried"] >= 2


def test_a_skeleton_beyond_the_first_batch_is_found_by_escalation():
    # k=1 with a cap of 1 is the paper's fixed top-1: the blocked task has no plan in it; without the cap
    # the producer keeps answering the root's requests (k, then 2k...) until a feasible skeleton comes
    world = make_world(2)
    _s, capped = _run(world, _producer(world, k=1, max_skeletons=1), directed=False, max_iterations=400)
    assert capped.status == "failed" and "blocked by body2" in capped.reason
    world = make_world(2)
    s, free = _run(world, _producer(world, k=1), directed=False)
    assert free.status == "succeeded", free.reason
    assert check_plan(world, free.plan.actions) == []
    assert free.plan.skeleton_index > 0 and s.stats()["skeletons_received"] > 1


def test_blockers_of_a_failure_direct_the_next_batch():
    # the toy's IK names the bodies in the way: "move body2 before picking body1" becomes a hint, and the
    # producer plans under it; the skeleton that solves the task comes from that directed batch
    world = make_world(3)
    s, result = _run(world, _producer(world, k=1), max_iterations=2000)
    assert result.status == "succeeded", result.reason
    assert check_plan(world, result.plan.actions) == []
    hints = result.stats["hints"]
    assert any("before pick(body1, p_body1)" in h and "body2" in h for h in hints), hints
    assert "directed" in [r["kind"] for r in s.source_log]
    assert s.entries[result.plan.skeleton_index].skeleton.extra.get("source") == "directed"


def test_a_certain_failure_ends_the_search_at_once_with_its_reason():
    world = make_world(1)
    region2 = world.region("region2")
    narrow = dataclasses.replace(region2, hi=region2.lo + world.body("body1").width / 2)  # body1 cannot fit
    world = dataclasses.replace(world, regions=(world.regions[0], narrow))
    _s, result = _run(world, _producer(world, k=50))
    assert result.status == "failed"
    assert result.stats["stopped_by"] == "unsolvable"
    assert "sample-pose(body1, region2)" in result.reason and "wider than region2" in result.reason
    assert result.stats["iterations"] <= 3  # no search beyond the first failure


def test_the_same_seed_gives_the_same_plan_with_one_playout_in_flight():
    plans = []
    for _ in range(2):
        world = make_world(3)
        _s, result = _run(world, _producer(world, k=2), seed=7, in_flight=1)
        assert result.status == "succeeded", result.reason
        plans.append([(n, tuple(map(str, a))) for n, a in result.plan.actions])
    assert plans[0] == plans[1]


def test_auto_picks_the_planner_by_the_length_of_the_first_plan():
    assert [choose_planner(n) for n in (4, 16, 20, 21, 36, 37, 72)] == [
        "kstar",
        "kstar",
        "kstar",
        "symk",
        "symk",
        GREEDY,
        GREEDY,
    ]
    world = make_world(2)
    producer = _producer(world)
    try:
        first = producer.take(producer.request("first"), timeout=30)
        assert first is not None and len(first.skeletons) == 1 and producer.planner == "kstar"
    finally:
        producer.close()


def test_a_static_list_still_works_and_reports_when_it_runs_out():
    # the old interface: a list (or iterator) of skeletons, read lazily
    _world, model, ev = toy(2)

    s = Search(iter(two_body_skeletons()[:1]), model, ev, SearchConfig(budget_s=10, max_iterations=200))
    result = s.run()
    assert result.status == "failed" and "all that were given" in result.reason
