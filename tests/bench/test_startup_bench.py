"""``etamp bench startup`` end to end (one repeat, against this same tree) and ``etamp bench port`` without
a PDDLStream checkout: it measures nothing and says why."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from services.cli import main

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.timeout(300)
def test_startup_bench_runs_the_tiny_package_in_both_trees(tmp_path: Path) -> None:
    out = tmp_path / "results"
    assert main(["bench", "startup", "--repeats", "1", "--against", str(REPO), "--out", str(out)]) == 0
    data = json.loads((out / "startup.json").read_text())
    assert set(data["median_s"]) == {"python -c pass", "this", "against"} and data["ratio"] > 0
    imports = data["imports"]["this"]
    assert imports["imports_s"] > 0 and not imports["pybullet"] and not imports["rerun"]
    assert "| etamp plan, this tree |" in (out / "startup.md").read_text()
    with pytest.raises(SystemExit) as exited:  # not a source tree of the project
        main(["bench", "startup", "--repeats", "1", "--against", str(tmp_path)])
    assert exited.value.code == 2


def test_port_bench_without_a_checkout_says_so(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("ETAMP_PDDLSTREAM_HOME", str(tmp_path / "none"))
    assert main(["bench", "port", "--out", str(tmp_path / "results")]) == 0
    assert "skipped: no PDDLStream checkout at" in capsys.readouterr().err
    assert not (tmp_path / "results").exists()
