"""The ports of PDDLStream's discrete_tamp and pybullet kuka examples (examples/pddlstream_discrete_tamp,
examples/pddlstream_kuka): their files and functions read from a PDDLStream checkout, planned and replayed
(issue 27). Without a checkout (CI has none) these tests skip, saying where it was looked for."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from examples.pddlstream_checkout import ENV, home, missing

REPO = Path(__file__).resolve().parents[2]
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]
pytestmark = pytest.mark.timeout(300)
PORTS = [
    ("examples.pddlstream_discrete_tamp", "discrete_tamp", "shift_one"),
    ("examples.pddlstream_kuka", "pybullet.kuka", "kitchen"),
]


def etamp(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*ETAMP, *args],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO), **(env or {})},
        capture_output=True,
        text=True,
        timeout=240,
    )


@pytest.mark.parametrize(("port", "example", "problem"), PORTS)
def test_without_a_checkout_the_port_says_where_it_looked(tmp_path: Path, port, example, problem) -> None:
    res = etamp("plan", "--package", port, "--problem-name", problem, env={ENV: str(tmp_path / "none")})
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"no PDDLStream checkout at {tmp_path / 'none'}" in res.stderr and ENV in res.stderr


@pytest.mark.parametrize(("port", "example", "problem"), PORTS)
def test_the_port_reads_the_checkouts_files(port, example, problem) -> None:
    why = missing(example)
    if why is not None:
        pytest.skip(why)
    from domains.package import load

    pkg = load(port)
    folder = home() / "examples" / example.replace(".", "/")
    assert pkg.domain_pddl == folder / "domain.pddl" and pkg.stream_pddl == folder / "stream.pddl"
    assert list(pkg.problems) == [problem]


@pytest.mark.parametrize(("port", "example", "problem"), PORTS)
def test_the_ports_problem_plans_and_replays(tmp_path: Path, port, example, problem) -> None:
    why = missing(example)
    if why is not None:
        pytest.skip(why)
    out = tmp_path / "plan.json"
    res = etamp("plan", "--package", port, "--problem-name", problem, "--budget", "120", "--out", str(out))
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    plan = json.loads(out.read_text())
    assert plan["status"] == "succeeded" and plan["actions"]
    res = etamp("validate", str(out))
    assert res.returncode == 0 and res.stdout.startswith("VALID"), res.stdout + res.stderr
