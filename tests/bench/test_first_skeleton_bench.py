"""``etamp bench first_skeleton``: fresh processes of this tree and another, timed to the first skeleton."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from services.cli import main

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.timeout(300)
def test_first_skeleton_bench_against_a_tree_writes_ratios(tmp_path, capsys) -> None:
    argv = ["bench", "first_skeleton", "--tasks", "transport-1", "--repeats", "1"]
    assert main([*argv, "--against", str(REPO), "--out", str(tmp_path)]) == 0
    (row,) = json.loads((tmp_path / "first_skeleton.json").read_text())
    assert row["task"] == "transport-1" and row["statuses"] == ["ok"] and row["same_first_plan"]
    assert row["wall_s"] > 0 and row["wall_other_s"] > 0
    assert "| transport-1 |" in (tmp_path / "first_skeleton.md").read_text()


def test_against_must_be_a_source_tree(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "first_skeleton", "--against", str(tmp_path)])
    assert exc.value.code == 2
    assert "not a source tree of this project" in capsys.readouterr().err
