"""``etamp skeletons``: output, and one-line errors with a non-zero exit code for what a user can fix."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from services.cli import main

PLANNER_FIXTURES = Path(__file__).parents[1] / "planner" / "fixtures"  # the planner tests' PDDLStream files
FIXTURES = PLANNER_FIXTURES / "kuka_style"


def test_family_json_has_skeletons_costs_and_stage_times(capsys):
    assert main(["skeletons", "transport", "--bodies", "2", "--k", "3", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert (
        data["status"] == "ok" and data["task"] == "transport-2" and data["planner"] == "kstar"
    )  # auto: 4-action first plan
    assert {"expansion", "topk", "retrace", "total"} <= set(data["timings"])
    assert [s["index"] for s in data["skeletons"]] == [0, 1, 2]
    first = data["skeletons"][0]
    assert first["cost"] == 4 and first["steps"][0] == {
        "type": "stream",
        "name": "sample-grasp",
        "inputs": ["body1"],
        "outputs": ["#g1"],
    }


def test_text_output_with_kstar(capsys):
    assert main(["skeletons", "cook", "--bodies", "1", "--k", "2", "--planner", "kstar"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("cook-1: ok:") and "top-k" in out and "clean(body1, sink)" in out


def test_pddlstream_files_written_elsewhere(capsys):
    args = [
        "skeletons",
        "--domain",
        str(FIXTURES / "domain.pddl"),
        "--stream",
        str(FIXTURES / "stream.pddl"),
        "--problem",
        str(FIXTURES / "one_object.pddl"),
        "--k",
        "2",
        "--json",
    ]
    assert main(args) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert data["status"] == "ok" and data["skeletons"]
    names = [s["name"] for s in data["skeletons"][0]["steps"]]
    assert names.index("clean") < names.index("cook")
    assert (
        ":fluents" not in captured.err
    )  # PDDLStream's fluent streams: accepted (their facts go to the stream)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["skeletons", "juggle"], "unknown task family 'juggle'; choose from transport, cook, regrasp"),
        (["skeletons", "transport", "--k", "0"], "--k must be at least 1, got 0"),
        (["skeletons"], "name a task family"),
        (["skeletons", "transport", "--bodies", "0"], "bodies must be at least 1"),
        (
            ["skeletons", "--domain", "nowhere.pddl", "--stream", "x", "--problem", "y"],
            "nowhere.pddl: no such file",
        ),
    ],
)
def test_user_errors_are_one_line_exit_2(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_malformed_pddl_names_file_and_line(tmp_path, capsys):
    bad = tmp_path / "domain.pddl"
    bad.write_text("(define (domain d)\n  (:predicates (p))\n  (:action a :parameters (x) :effect (p)))\n")
    args = [
        "skeletons",
        "--domain",
        str(bad),
        "--stream",
        str(FIXTURES / "stream.pddl"),
        "--problem",
        str(FIXTURES / "problem.pddl"),
    ]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert f"{bad}:3: expected a variable ('?name') in the parameter list, found 'x'" in err


def test_unsolvable_goal_exits_1(tmp_path, capsys):
    problem = tmp_path / "problem.pddl"
    problem.write_text((FIXTURES / "one_object.pddl").read_text().replace("(Graspable celery)", ""))
    args = [
        "skeletons",
        "--domain",
        str(FIXTURES / "domain.pddl"),
        "--stream",
        str(FIXTURES / "stream.pddl"),
        "--problem",
        str(problem),
    ]
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("etamp skeletons: error: unsolvable: the goal is unreachable")


def test_timeout_exits_3_and_level_limit_4(capsys):
    assert main(["skeletons", "transport", "--bodies", "2", "--timeout", "0.01"]) == 3
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("etamp skeletons: error: timeout: ")
    assert main(["skeletons", "transport", "--bodies", "1", "--max-level", "1"]) == 4
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == (
        "etamp skeletons: error: level-limit: the goal is not reachable with streams expanded to level 1; "
        "raise --max-level"
    )


def test_help_lists_the_exit_codes(capsys):
    with pytest.raises(SystemExit) as info:
        main(["skeletons", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for line in (
        "0  skeletons found",
        "1  no skeleton exists",
        "2  bad input",
        "3  out of time",
        "4  --max-level",
    ):
        assert line in out


SEMANTICS = PLANNER_FIXTURES


def _files(name: str, problem: Path | None = None) -> list[str]:
    d = SEMANTICS / name
    return [
        "--domain",
        str(d / "domain.pddl"),
        "--stream",
        str(d / "stream.pddl"),
        "--problem",
        str(problem or d / "problem.pddl"),
    ]


def test_costs_and_optimistic_values_from_the_command_line(capsys):
    assert main(["skeletons", *_files("costs"), "--planner", "kstar", "--k", "6", "--json"]) == 0
    captured = capsys.readouterr()
    assert [s["cost"] for s in json.loads(captured.out)["skeletons"]] == [5, 5.5, 7, 7.5, 9, 11]
    assert "function airtime is computed by the domain's Python functions" in captured.err
    assert (
        main(
            [
                "skeletons",
                *_files("costs"),
                "--planner",
                "kstar",
                "--k",
                "6",
                "--json",
                "--optimistic-value",
                "Airtime=5",
            ]
        )
        == 0
    )
    assert [s["cost"] for s in json.loads(capsys.readouterr().out)["skeletons"]][:2] == [5.5, 9]


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("Airtime", "expected FUNCTION=VALUE"),
        (
            "Airtme=2",
            "'airtme' is not a declared function (declared: airtime, handover, launchcost, roadcost)",
        ),
        ("Airtime=-1", "the value must be a non-negative number"),
        ("Airtime=x", "'x' is not a number"),
    ],
)
def test_bad_optimistic_values_exit_2(value, message, capsys):
    assert main(["skeletons", *_files("costs"), "--planner", "kstar", "--optimistic-value", value]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_a_cost_without_a_value_exits_2(tmp_path, capsys):
    problem = tmp_path / "problem.pddl"
    problem.write_text(
        (SEMANTICS / "costs" / "problem.pddl").read_text().replace("(= (RoadCost hub customer) 2.5)", "")
    )
    assert main(["skeletons", *_files("costs", problem), "--planner", "kstar"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(
        "etamp skeletons: error: action drive: the cost (roadcost hub customer) has no value"
    )


def test_bad_files_exit_2_naming_file_and_line(tmp_path, capsys):
    problem = tmp_path / "problem.pddl"
    problem.write_text(
        (SEMANTICS / "rule" / "problem.pddl").read_text().replace("(:domain painter)", "(:domain paint)")
    )
    assert main(["skeletons", *_files("rule", problem)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"etamp skeletons: error: {problem}:2: the problem is for domain 'paint', "
        f"but {SEMANTICS / 'rule' / 'domain.pddl'} defines 'painter'; fix "
        "'(:domain ...)' or give the right domain file"
    )
    latin = tmp_path / "stream.pddl"
    latin.write_bytes(
        (SEMANTICS / "rule" / "stream.pddl").read_bytes().replace(b"; Strokes", "; Strøkes".encode("latin-1"))
    )
    args = [
        "skeletons",
        "--domain",
        str(SEMANTICS / "rule" / "domain.pddl"),
        "--stream",
        str(latin),
        "--problem",
        str(SEMANTICS / "rule" / "problem.pddl"),
    ]
    assert main(args) == 2
    assert capsys.readouterr().err.strip() == (
        f"etamp skeletons: error: {latin}:1: the file is not UTF-8 text: byte 0xf8 "
        "at column 6; save it as UTF-8 (PDDL needs only ASCII)"
    )
