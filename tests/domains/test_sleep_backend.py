"""The CPU-free sleep backend: deterministic outputs, requested failures, registry lookup."""

from __future__ import annotations

import pytest

from domains.backends import get_backend
from domains.sleep_backend import SleepBackend
from services.planner.evaluation import EvalRequest


def test_registered_under_family_sleep() -> None:
    assert isinstance(get_backend("sleep"), SleepBackend)


def test_sleep_is_deterministic_by_seed() -> None:
    b = SleepBackend()
    w1, w2 = b.build_world({"family": "sleep", "seed": 4}), b.build_world({"family": "sleep", "seed": 4})
    req = EvalRequest("sleep", (1,), None, seed=11, samples=3)
    r1, r2 = b.evaluate(w1, req), b.evaluate(w2, req)
    assert r1.ok and r1.outputs == r2.outputs and len(r1.outputs) == 3
    assert r1.outputs[0][0] == 1.0 and r1.elapsed_s >= 0.001
    other = b.evaluate(w1, EvalRequest("sleep", (1,), None, seed=12))
    assert other.outputs[0][1] != r1.outputs[0][1]
    other_scene = b.evaluate(b.build_world({"family": "sleep", "seed": 5}), req)
    assert other_scene.outputs != r1.outputs


def test_failures_are_results() -> None:
    b = SleepBackend()
    w = b.build_world({"family": "sleep"})
    assert b.evaluate(w, EvalRequest("fail", (), None, 0)).reason == "requested failure"
    unknown = b.evaluate(w, EvalRequest("warp", (), None, 0))
    assert not unknown.ok and "known: sleep" in (unknown.reason or "")
    assert not b.evaluate(w, EvalRequest("sleep", ("soon",), None, 0)).ok
    assert not b.evaluate(w, EvalRequest("sleep", (10**9,), None, 0)).ok
    with pytest.raises(RuntimeError):
        b.evaluate(w, EvalRequest("raise", (), None, 0))
