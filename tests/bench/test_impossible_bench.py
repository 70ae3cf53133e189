"""``etamp bench impossible``: the too-small goal region fails at once, and the file says so."""

from __future__ import annotations

import json

import pytest

from services.cli import main


@pytest.mark.timeout(120)
def test_impossible_bench_records_a_fast_failure_naming_body_and_region(tmp_path, capsys) -> None:
    assert main(["bench", "impossible", "--repeats", "1", "--out", str(tmp_path)]) == 0
    (row,) = json.loads((tmp_path / "impossible.json").read_text())
    assert row["status"] == "failed" and "body1" in row["reason"] and "region2" in row["reason"]
    assert "Time to the failure: median" in (tmp_path / "impossible.md").read_text()  # no timed assertion
