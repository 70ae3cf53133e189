"""``etamp bench arm_split`` end to end on one small scene: every motion's CPU split into its parts."""

from __future__ import annotations

import json

import pytest

from services.cli import main


@pytest.mark.timeout(300)
def test_arm_split_accounts_for_each_motion(tmp_path) -> None:
    out = tmp_path / "results"
    assert main(["bench", "arm_split", "--tasks", "transport-1", "--seeds", "1", "--out", str(out)]) == 0
    rows = json.loads((out / "arm_split.json").read_text())["rows"]
    assert rows and all(r["ok"] for r in rows)
    for r in rows:
        parts = r["edges_ms"] + r["shortcut_ms"] + r["paths_ms"] + r["rest_ms"]
        assert r["paths_ms"] > 0 and abs(parts - r["cpu_ms"]) < 1e-6 * max(1.0, r["cpu_ms"])
    assert "| transport-1 |" in (out / "arm_split.md").read_text()


def test_arm_split_refuses_a_mobile_task(capsys) -> None:
    assert main(["bench", "arm_split", "--tasks", "cook-2"]) == 2
    assert "--tasks: cook-2" in capsys.readouterr().err
