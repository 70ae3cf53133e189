"""``etamp bench dispatch``: the fleet table, the knee, and the comparison with another tree, end to end on
real worker processes (tiny runs: the figures themselves are the benchmark's, not the test's)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.dispatch import knee
from services.cli import main

REPO = Path(__file__).resolve().parents[2]


def _row(workers: int, concurrency: int, efficiency: float) -> dict:
    return {
        "workers": workers,
        "concurrency": concurrency,
        "slots": workers * concurrency,
        "efficiency": efficiency,
    }


def test_the_knee_is_the_largest_fleet_still_near_ideal() -> None:
    rows = [_row(1, 1, 0.97), _row(64, 1, 0.7), _row(32, 1, 0.93), _row(32, 8, 0.5)]
    assert knee(rows) == "last at 0.9 of ideal: 32 x 1 (32 slots, 0.93); first below: 64 x 1 (64 slots, 0.70)"
    assert knee(rows[:1]).startswith("no knee up to 1 x 1")
    assert knee([_row(4, 1, 0.5)]).startswith("below 0.9 of ideal already at 4 x 1")


@pytest.mark.timeout(300)
def test_fleets_with_slots_per_process_and_a_comparison_with_another_tree(tmp_path: Path) -> None:
    args = ["--workers", "1,2", "--concurrency", "1,2", "--evals-per-worker", "3", "--repeats", "1"]
    args += ["--overhead-evals", "20", "--write", "--out", str(tmp_path)]
    assert main(["bench", "dispatch", *args, "--real", "", "--world-family", "sleep", "--worlds", "1"]) == 0
    data = json.loads((tmp_path / "dispatch.json").read_text())
    fleet = data["fleet"]
    assert [(r["workers"], r["concurrency"], r["slots"]) for r in fleet] == [
        (1, 1, 1),
        (2, 1, 2),
        (1, 2, 2),
        (2, 2, 4),
    ]
    for r in fleet:
        assert r["evals"] == 3 * r["slots"] and r["in_flight"] == 2 * r["slots"]
        assert r["efficiency"] > 0 and r["coordinator_us"] > 0 and r["p50_ms"] <= r["p99_ms"]
    assert data["overhead"]["zenoh_pipelined_us"] > data["overhead"]["direct_us"]
    table = (tmp_path / "dispatch.md").read_text()
    assert "coordinator CPU us/eval" in table and "Knee:" in table and "load average" in table
    # this tree against itself: the rounds run in fresh processes of either tree, and the ratios come out
    compare = ["--workers", "2", "--concurrency", "1", "--evals-per-worker", "3", "--repeats", "1"]
    compare += ["--overhead-evals", "20", "--against", str(REPO), "--write", "--out", str(tmp_path)]
    assert main(["bench", "dispatch", *compare]) == 0
    text = (tmp_path / "dispatch-against.md").read_text()
    assert "2 x 1: coordinator CPU us/eval" in text and "overhead pipelined us" in text
    runs = json.loads((tmp_path / "dispatch-against.json").read_text())["runs"]
    assert len(runs["this"]) == len(runs["other"]) == 1
