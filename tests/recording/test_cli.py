"""``etamp record``: a plan file turned into a recording; bad input is one clear line, not a traceback."""

from __future__ import annotations

import argparse
import json

import pytest

from domains.pybullet.sample_plan import plan_file
from services.errors import CliError
from services.recording import cli, read_recording


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_record_a_plan_file(tmp_path, capsys):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan_file()))
    assert cli.run(_args(str(path))) == 0
    out = tmp_path / "plan.rrd"
    assert f"wrote {out}" in capsys.readouterr().out
    content = read_recording(out)
    assert content.recording_id == "plan" and content.complete
    assert len(content.column("log/plan", "TextLog:text", "plan")) == 5
    assert len(content.column("world/robot/panda_hand", "Transform3D:translation", "plan")) > 20


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (None, "no plan file at"),
        ("{not json", "is not JSON (line 1"),
        ('{"actions": []}', "needs a 'scene' object"),
    ],
)
def test_bad_plan_files_are_clear_errors(tmp_path, text, message):
    path = tmp_path / "bad.json"
    if text is not None:
        path.write_text(text)
    with pytest.raises(CliError, match=message.replace("(", r"\(")):
        cli.run(_args(str(path)))


def test_a_plan_that_cannot_be_animated_is_reported(tmp_path):
    bad = plan_file()
    bad["actions"][1]["trajectory"] = [[0.0] * 3]
    path = tmp_path / "short.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(CliError, match="incomplete: 1 step"):
        cli.run(_args(str(path), "-o", str(tmp_path / "x.rrd")))
