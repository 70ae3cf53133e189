"""A real job's recording as the pipeline writes it (SymK, the PW-UCT search, pybullet streams in-process):
plans are animated when the search finds them, cheaper ones replace them, the final plan is the last."""

from __future__ import annotations

import numpy as np
import pytest

from services.coordinator.in_process_worlds import InProcessWorldEvaluator
from services.coordinator.pipeline import run_pipeline
from services.coordinator.spec import JobSpec
from services.recording import JobRecording, read_recording

pytestmark = pytest.mark.timeout(180)


def test_anytime_job_animates_each_plan_when_found_and_ends_on_the_best(tmp_path):
    path = tmp_path / "anytime.rrd"
    spec = JobSpec(
        task={"family": "transport", "bodies": 1, "seed": 0},
        k=10,
        budget_s=12,
        stop="budget",
        seed=0,
        in_flight=1,
    )
    rec = JobRecording(path, "job-anytime")
    try:
        outcome = run_pipeline(spec, lambda scene: InProcessWorldEvaluator(scene), recorder=rec)
    finally:
        rec.close()
    assert outcome.status == "succeeded", outcome.reason
    assert rec.errors == 0
    content = read_recording(path)
    improvements = outcome.stats["best_over_time"]
    steps = content.column("plan/steps", "TextDocument:text", "search_time")
    assert len(steps) == len(improvements) >= 2  # one document per plan found (two within 0.5 s here)
    found_at = [t for t, _ in steps]
    # each plan is shown while the search goes on, not only at the end
    last_snapshot = max(t for t, _ in content.column("search/tree", "GraphNodes:node_ids", "search_time"))
    assert found_at[0] < last_snapshot
    costs = [float(v[0].split("cost ", 1)[1].split(",", 1)[0]) for _, v in steps]
    assert costs == sorted(costs, reverse=True)  # each cheaper than the one it replaced
    assert costs[-1] == pytest.approx(outcome.plan["cost"], abs=1e-3)
    lines = [v[0] for _, v in content.column("log/plan", "TextLog:text", "plan")]
    assert [line.split(": ", 1)[1].split("(")[0] for line in lines] == [
        a["name"] for a in outcome.plan["actions"]
    ]
    # at the end of the plan timeline, body1 is where the final plan put it
    end = max(t for t, _ in content.column("world/robot/panda_hand", "Transform3D:translation", "plan"))
    final = outcome.plan["actions"][-1]
    placed = next(a for a in reversed(outcome.plan["actions"]) if a["name"] == "place")
    body = content.latest_at("world/bodies/body1", "Transform3D:translation", "plan", end)[0]
    assert np.allclose(body[:2], placed["values"]["p"][:2], atol=5e-3), (
        body,
        placed["values"]["p"],
        final["name"],
    )
