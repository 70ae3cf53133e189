"""``etamp bench pddlstream`` without a PDDLStream installation: it runs nothing, says what it looked for
and that it is a benchmark, not a test dependency, and exits 0 (a skip, not a failure)."""

from __future__ import annotations

from bench import pddlstream


def test_without_pddlstream_it_skips_naming_what_it_looks_for(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(pddlstream.HOME_ENV, str(tmp_path / "nowhere"))
    monkeypatch.setenv(pddlstream.PYTHON_ENV, str(tmp_path / "python"))
    assert pddlstream.main(["--rounds", "1", "--out", str(tmp_path / "out")]) == 0
    text = capsys.readouterr().out
    assert "skipped" in text and str(tmp_path / "nowhere" / "pddlstream" / "__init__.py") in text
    assert pddlstream.HOME_ENV in text and "never a test dependency" in text
    assert not (tmp_path / "out").exists()


def test_the_rows_and_their_checks():
    assert [r.name for r in pddlstream.ROWS][:6] == [f"continuous_tamp/{p}" for p in pddlstream.CTAMP]
    cells = pddlstream.summary(
        pddlstream.ROWS[:1],
        [
            {"row": "continuous_tamp/mirror", "system": "etamp", "ok": True, "wall_s": 1.0},
            {"row": "continuous_tamp/mirror", "system": "pddlstream", "ok": True, "wall_s": 4.0},
        ],
        rounds=1,
    )
    assert cells[0]["ratio"] == 0.25 and cells[0]["met"] is True
