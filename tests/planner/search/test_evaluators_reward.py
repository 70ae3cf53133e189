"""The in-process evaluator and the reward (eq. 13)."""

from __future__ import annotations

from services.planner.evaluation import EvalRequest, EvalResult
from services.planner.in_process import InProcessEvaluator
from services.planner.search import reward


def _echo(request: EvalRequest) -> EvalResult:
    if request.stream == "boom":
        raise ZeroDivisionError("division by zero")
    return EvalResult(ok=True, outputs=[[request.seed]])


def test_synchronous_evaluator_returns_done_futures_and_turns_exceptions_into_failures():
    ev = InProcessEvaluator(_echo)
    fut = ev.submit(EvalRequest("s", (), {}, seed=5))
    assert fut.done() and fut.result().outputs == [[5]] and ev.capacity == 1
    bad = ev.submit(EvalRequest("boom", (), {}, seed=0)).result()
    assert not bad.ok and "ZeroDivisionError" in bad.reason and bad.worker == "in-process"


def test_thread_pool_evaluator_runs_requests_concurrently():
    with InProcessEvaluator(_echo, workers=3) as ev:
        futures = [ev.submit(EvalRequest("s", (), {}, seed=i)) for i in range(20)]
        assert [f.result().outputs[0][0] for f in futures] == list(range(20))
        assert ev.capacity == 3


def test_reward_orders_failures_below_plans_and_cheaper_plans_above_dearer_ones():
    deep_fail = reward(3, 4, 2.0, False)
    shallow_fail = reward(1, 4, 2.0, False)
    cheap, dear = reward(4, 4, 1.0, True), reward(4, 4, 3.0, True)
    assert 0 <= shallow_fail < deep_fail <= 0.2 < 1.1 < dear < cheap <= 1.2
    assert reward(0, 0, 0.0, False) == 0.0  # no decisions bound: no progress, no division by zero


def test_a_deeper_failure_never_scores_below_a_shallower_one_whatever_the_motion():
    # eq. 13 taken literally rewards failing before the robot moves; progress must dominate
    assert reward(4, 4, 50.0, False) > reward(1, 4, 0.0, False)
    assert reward(2, 4, 1e9, False) >= reward(1, 4, 0.0, False)
    assert reward(2, 4, 1.0, False) > reward(2, 4, 3.0, False)  # at equal depth, less motion is better


def test_the_cache_counts_evaluation_time_per_stream_kind_and_a_hit_is_not_an_evaluation():
    from services.planner.search.cache import EvalCache

    cache = EvalCache(InProcessEvaluator(_echo), seed=0)
    a = cache.request("plan-motion", (1, 2), {}, "d0", 0)
    assert cache.request("plan-motion", (1, 2), {}, "d0", 0) is a  # the same question: a hit
    b = cache.request("plan-motion", (1, 3), {}, "d0", 0)
    v = cache.request("plan-motion", (1, 2), {}, "d1", 0, verify=((1,),))
    assert cache.hits == 1 and cache.evaluations == 3
    times = cache.stream_time()
    assert set(times) == {"plan-motion", "plan-motion (verify)"}
    assert times["plan-motion"]["evaluations"] == 2 and times["plan-motion (verify)"]["evaluations"] == 1
    # the evaluator's own measurement of each evaluation, summed
    total = a.result().elapsed_s + b.result().elapsed_s
    assert abs(times["plan-motion"]["seconds"] - total) < 1e-6
    assert abs(times["plan-motion (verify)"]["seconds"] - v.result().elapsed_s) < 1e-6
