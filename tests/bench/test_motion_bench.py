"""``etamp bench motion`` end to end on one small scene: the stream and the old path plan the same problems,
and the full check finds nothing wrong with any path the stream returns."""

from __future__ import annotations

import json

import pytest

from services.cli import main


@pytest.mark.timeout(300)
def test_motion_bench_plans_each_problem_both_ways(tmp_path) -> None:
    out = tmp_path / "results"
    assert main(["bench", "motion", "--tasks", "cook-2", "--seeds", "1", "--out", str(out)]) == 0
    rows = json.loads((out / "motion.json").read_text())["rows"]
    kinds = {r["kind"] for r in rows}
    assert {"base", "base-holding"} <= kinds
    assert all(r["new_ok"] and r["old_ok"] and not r["rejected"] for r in rows)
    text = (out / "motion.md").read_text()
    assert "| cook-2 | base |" in text and "Base motion median (CPU)" in text


def test_motion_bench_refuses_an_unknown_task(capsys) -> None:
    assert main(["bench", "motion", "--tasks", "kitchen-2"]) == 2
    assert "--tasks" in capsys.readouterr().err
