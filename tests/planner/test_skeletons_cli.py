"""``etamp skeletons``: output, and one-line errors with a non-zero exit code for what a user can fix."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from services.cli import main

FIXTURES = Path(__file__).parent / "fixtures" / "kuka_style"


def test_family_json_has_skeletons_costs_and_stage_times(capsys):
    assert main(["skeletons", "transport", "--bodies", "2", "--k", "3", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["status"] == "ok" and data["task"] == "transport-2" and data["planner"] == "symk"
    assert {"expansion", "topk", "retrace", "total"} <= set(data["timings"])
    assert [s["index"] for s in data["skeletons"]] == [0, 1, 2]
    first = data["skeletons"][0]
    assert first["cost"] == 4 and first["steps"][0] == {"type": "stream", "name": "sample-grasp",
                                                        "inputs": ["body1"], "outputs": ["#g1"]}


def test_text_output_with_kstar(capsys):
    assert main(["skeletons", "cook", "--bodies", "1", "--k", "2", "--planner", "kstar"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("cook-1: ok:") and "top-k" in out and "clean(body1, sink)" in out


def test_pddlstream_files_written_elsewhere(capsys):
    args = ["skeletons", "--domain", str(FIXTURES / "domain.pddl"), "--stream", str(FIXTURES / "stream.pddl"),
            "--problem", str(FIXTURES / "one_object.pddl"), "--k", "2", "--json"]
    assert main(args) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert data["status"] == "ok" and data["skeletons"]
    names = [s["name"] for s in data["skeletons"][0]["steps"]]
    assert names.index("clean") < names.index("cook")
    assert ":fluents ignored" in captured.err  # PDDLStream's fluent streams: accepted, with a warning


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["skeletons", "juggle"], "unknown task family 'juggle'; choose from transport, cook, regrasp"),
        (["skeletons", "transport", "--k", "0"], "--k must be at least 1, got 0"),
        (["skeletons"], "name a task family"),
        (["skeletons", "transport", "--bodies", "0"], "bodies must be at least 1"),
        (["skeletons", "--domain", "nowhere.pddl", "--stream", "x", "--problem", "y"], "nowhere.pddl: no such file"),
    ],
)
def test_user_errors_are_one_line_exit_2(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_malformed_pddl_names_file_and_line(tmp_path, capsys):
    bad = tmp_path / "domain.pddl"
    bad.write_text("(define (domain d)\n  (:predicates (p))\n  (:action a :parameters (x) :effect (p)))\n")
    args = ["skeletons", "--domain", str(bad), "--stream", str(FIXTURES / "stream.pddl"),
            "--problem", str(FIXTURES / "problem.pddl")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert f"{bad}:3: expected a variable ('?name') in the parameter list, found 'x'" in err


def test_unsolvable_goal_exits_non_zero(tmp_path, capsys):
    problem = tmp_path / "problem.pddl"
    problem.write_text((FIXTURES / "one_object.pddl").read_text().replace("(Graspable celery)", ""))
    args = ["skeletons", "--domain", str(FIXTURES / "domain.pddl"), "--stream", str(FIXTURES / "stream.pddl"),
            "--problem", str(problem)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("etamp skeletons: error: unsolvable: the goal is unreachable")
