"""The ports of PDDLStream's discrete_tamp and pybullet kuka examples (examples/pddlstream_discrete_tamp,
examples/pddlstream_kuka): their files and functions read from a PDDLStream checkout, planned and replayed
(issue 27). Without a checkout (CI has none) these tests skip, saying where it was looked for."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from examples.pddlstream_checkout import ENV, home, missing
from tests.domains.package_support import etamp as run_etamp
from tests.domains.package_support import plan_and_validate

pytestmark = pytest.mark.timeout(300)
PORTS = [
    ("examples.pddlstream_discrete_tamp", "discrete_tamp", "shift_one"),
    ("examples.pddlstream_kuka", "pybullet.kuka", "kitchen"),
]


def etamp(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return run_etamp(*args, env=env, timeout=240)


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
    plan_and_validate(tmp_path, port, problem, timeout=240)
