"""``etamp bench --suite paper --quick`` end to end: real planning, real worker process, files consistent."""

from __future__ import annotations

import csv

import pytest

from bench.paper import QUICK
from services.cli import main


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_quick_suite_writes_consistent_results(tmp_path, capsys) -> None:
    out = tmp_path / "results"
    assert main(["bench", "--suite", "paper", "--quick", "--no-progress", "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "runs.csv").open()))
    planned = len(QUICK["tasks"]) * QUICK["instances"] * len(QUICK["workers"]) * 2  # two planners
    assert len(rows) == planned
    assert {r["planner"] for r in rows} == {"eTAMP", "single-skeleton"}
    assert {r["k"] for r in rows} == {"50", "1"}
    for r in rows:
        assert r["status"] in ("succeeded", "failed") and r["success"] in ("0", "1")
        assert 0 < float(r["time_s"]) <= float(r["budget_s"]) + 15
        # every returned plan went through the independent validator, and it accepted every one
        assert r["valid"] == ("1" if r["status"] == "succeeded" else ""), r
        assert r["success"] == ("1" if r["status"] == "succeeded" else "0") and not r["validation_issue"], r
    table = (out / "table.md").read_text()
    assert "paper eTAMP (s)" in table and "| transport-1 | eTAMP | 1 | 2 |" in table
    body = [
        line for line in table.splitlines() if line.startswith("| transport") or line.startswith("| cook")
    ]
    assert len(body) == len(QUICK["tasks"]) * 2
    for line in body:
        rate = float(line.split("|")[5].strip().rstrip("%")) / 100
        assert 0 <= rate <= 1
    # the table's success rate of each row is the CSV's
    t1 = [r for r in rows if r["task"] == "transport-1" and r["planner"] == "eTAMP"]
    rate = sum(int(r["success"]) for r in t1) / len(t1)
    assert f"| transport-1 | eTAMP | 1 | 2 | {rate:.0%} |" in table
    png = (out / "fig6.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert '"cores"' in (out / "machine.json").read_text()
    # --from-csv rebuilds the same table without planning
    again = tmp_path / "again"
    assert main(["bench", "paper", "--from-csv", str(out / "runs.csv"), "--out", str(again)]) == 0
    strip = lambda t: [x for x in t.splitlines() if x.startswith("|")]  # noqa: E731 (the command line differs)
    assert strip((again / "table.md").read_text()) == strip(table)
