"""`etamp plan` on hostile domain-package input (issue 24): deeply nested PDDL is exit 2 naming the file, the
line and the limit (it was a RecursionError traceback); a value of the wrong type is exit 2 naming the
object where the stream function declares its type, and otherwise fails the job at the first evaluation
naming the object (it failed with the stream's TypeError alone)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "blocks1d"
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]
pytestmark = pytest.mark.timeout(240)


def plan(tmp_path: Path, problem: str, values: dict, package: str = "examples.blocks1d", *extra: str):
    (tmp_path / "p.pddl").write_text(problem)
    (tmp_path / "v.json").write_text(json.dumps(values))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join((str(REPO), str(tmp_path)))}
    cmd = [*ETAMP, "plan", "--package", package, "--problem", str(tmp_path / "p.pddl")]
    cmd += ["--values", str(tmp_path / "v.json"), "--budget", "60", *extra]
    return subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=180)


PROBLEM = (EXAMPLE / "problems" / "blocked.pddl").read_text()
VALUES = json.loads((EXAMPLE / "problems" / "blocked.json").read_text())


def test_deeply_nested_pddl_is_exit_2_naming_the_line_and_the_limit(tmp_path):
    deep = PROBLEM.replace("(:goal (In a red))", "(:goal " + "(and " * 600 + "(In a red)" + ")" * 600 + ")")
    res = plan(tmp_path, deep, VALUES)
    assert res.returncode == 2, res.stderr[-2000:]
    assert "p.pddl:9: parentheses nested more than 64 deep" in res.stderr and "the limit is 64" in res.stderr
    assert "Traceback" not in res.stderr and "RecursionError" not in res.stderr


def test_a_value_of_a_declared_type_is_checked_before_planning(tmp_path):
    res = plan(tmp_path, PROBLEM, {**VALUES, "pb": "abc"})
    assert res.returncode == 2, res.stderr[-2000:]
    assert "values of 'pb' (\"abc\")" in res.stderr and "'pose' (float)" in res.stderr
    assert "(pose b pb)" in res.stderr and "Traceback" not in res.stderr


def test_without_declared_types_the_first_evaluation_names_the_object(tmp_path):
    pkg = tmp_path / "untyped1d"
    pkg.mkdir()
    for name in ("domain.pddl", "stream.pddl"):
        (pkg / name).write_text((EXAMPLE / name).read_text())
    (pkg / "__init__.py").write_text(
        textwrap.dedent("""
        from examples.blocks1d import FUNCTIONS, DECISIONS, STREAMS as TYPED
        DOMAIN_PDDL, STREAM_PDDL = "domain.pddl", "stream.pddl"
        # the same functions without their type hints: nothing to check the values by at submission
        STREAMS = {name: (lambda fn: lambda *args: fn(*args))(fn) for name, fn in TYPED.items()}
        """)
    )
    res = plan(tmp_path, PROBLEM, {**VALUES, "red": "abc"}, "untyped1d", "--json")
    assert res.returncode == 1, res.stderr[-2000:]
    outcome = json.loads(res.stdout)
    assert outcome["status"] == "failed", outcome
    assert "the values of problem object" in outcome["reason"] and "red" in outcome["reason"], outcome[
        "reason"
    ]
    assert "raised TypeError" in outcome["reason"]
