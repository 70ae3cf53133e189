"""``etamp bench examples`` end to end: the example packages planned for real, every plan replayed."""

from __future__ import annotations

import json

import pytest

from bench.examples import summary
from services.cli import main


@pytest.mark.timeout(300)
def test_examples_bench_plans_and_replays_each_problem(tmp_path, capsys) -> None:
    out = tmp_path / "results"
    assert (
        main(["bench", "examples", "--seeds", "1", "--problems", "blocks1d/blocked", "--out", str(out)]) == 0
    )
    data = json.loads((out / "examples.json").read_text())
    (row,) = data["summary"]
    assert row["problem"] == "blocks1d/blocked" and row["valid"] == 1 and row["actions"] == [8]
    (run,) = data["runs"]["blocks1d/blocked"]
    assert run["status"] == "succeeded" and run["valid"] and run["issue"] is None
    assert "| blocks1d/blocked | 1 | 1 |" in (out / "examples.md").read_text()


def test_a_plan_the_replay_rejects_is_no_success() -> None:
    runs = [
        {
            "seed": 1,
            "status": "succeeded",
            "wall_s": 0.2,
            "actions": 8,
            "cost": 5.6,
            "valid": True,
            "issue": None,
        },
        {
            "seed": 2,
            "status": "succeeded",
            "wall_s": 0.1,
            "actions": 8,
            "cost": 5.0,
            "valid": False,
            "issue": "step 3: a overlaps b",
        },
        {
            "seed": 3,
            "status": "failed",
            "wall_s": 9.0,
            "actions": None,
            "cost": None,
            "valid": False,
            "issue": "out of time",
        },
    ]
    s = summary("p", runs)
    assert (s["valid"], s["median_s"], s["max_s"], s["costs"]) == (1, 0.2, 0.2, [5.6])
    assert s["failures"] == ["out of time", "step 3: a overlaps b"]
