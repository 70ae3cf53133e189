"""``etamp bench live`` end to end on a small run: real jobs through the real service, viewers that get the
finished file byte for byte, the latency probe, and the result files."""

from __future__ import annotations

import json

import pytest

from services.cli import main


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_small_live_benchmark_writes_its_figures(tmp_path, capsys) -> None:
    out = tmp_path / "live"
    rc = main(
        [
            "bench",
            "live",
            "--repeats",
            "1",
            "--tasks",
            "transport-1",
            "--viewers",
            "2",
            "--events",
            "3",
            "--latency-gap",
            "0.5",
            "--no-browser",
            "--out",
            str(out),
        ]
    )
    assert rc == 0, capsys.readouterr().err
    figures = json.loads((out / "live.json").read_text())
    cost = {r["viewers"]: r for r in figures["relay_cost"]}
    assert set(cost) == {0, 2} and cost[0]["planning_ratio"] == 1.0
    assert cost[2]["relayed_mb"] == pytest.approx(
        2 * cost[2]["recording_kb"] / 1024, rel=0.05
    )  # two whole files
    assert cost[0]["relay_share"] == 0.0 and cost[2]["loop_cpu_s"] > 0 and cost[2]["planning_cpu_s"] > 0
    [lat] = figures["latency"]
    assert lat["where"] == "HTTP client" and lat["received"] == 3 and 0 < lat["median_s"] < 5
    table = (out / "table.md").read_text()
    assert "| transport-1 | 2 | 1 |" in table and "| HTTP client | 3 |" in table
