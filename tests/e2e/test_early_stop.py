"""A job whose workers all die after it found a plan, in the anytime mode, is a success with a warning that
names the cause, never a plain success (issue 17, item 6)."""

from __future__ import annotations

import os
import signal
import threading
from typing import Any

import pytest

from services.coordinator.local_workers import embedded_pool
from services.coordinator.pipeline import early_stop_warning, run_pipeline
from services.coordinator.spec import JobSpec
from tests.e2e.bus_support import wait_until

pytestmark = pytest.mark.timeout(180)


def test_workers_lost_after_the_first_plan_is_a_success_with_a_warning() -> None:
    spec = JobSpec(task={"family": "transport", "bodies": 1, "seed": 0}, k=10, budget_s=120, stop="budget")
    with embedded_pool(2, "t-early", no_worker_grace_s=2.0) as (pool, _workers):
        box: dict[str, Any] = {}
        best: list[float] = []

        def progress(p: dict[str, Any]) -> None:
            if p.get("best_cost") is not None:
                best.append(p["best_cost"])

        job = threading.Thread(
            target=lambda: box.update(
                outcome=run_pipeline(spec, lambda scene: pool.bind_job("job-early", scene), progress=progress)
            )
        )
        job.start()
        wait_until(lambda: bool(best), 90, "a first plan")
        for w in pool.workers():
            os.kill(w["pid"], signal.SIGKILL)
        job.join(60)
        assert not job.is_alive()
    outcome = box["outcome"]
    assert outcome.status == "succeeded" and outcome.plan is not None
    assert outcome.stats["search"]["stopped_by"] == "evaluator unavailable"
    assert outcome.warning is not None
    assert "stopped early" in outcome.warning and "no live workers" in outcome.warning, outcome.warning


def test_no_warning_for_a_search_that_ran_as_asked() -> None:
    spec = JobSpec(task={"family": "transport"}, budget_s=30)
    assert early_stop_warning({"stopped_by": "first", "elapsed_s": 1.0}, spec) is None
    assert early_stop_warning({"stopped_by": "budget", "elapsed_s": 30.0}, spec) is None
    text = early_stop_warning({"stopped_by": "node limit", "elapsed_s": 4.0}, spec)
    assert text is not None and "node limit" in text and "4.0 s of the 30 s budget" in text
