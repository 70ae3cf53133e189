"""The port of PDDLStream's continuous_tamp (examples/pddlstream_tamp): its files and functions read from a
PDDLStream checkout, unchanged, planned and replayed (issue 28). Without a checkout (CI has none) these
tests skip, saying where the checkout was looked for; the one on a missing checkout always runs."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from examples.pddlstream_checkout import ENV, home, missing
from tests.domains.package_support import etamp as run_etamp
from tests.domains.package_support import plan_and_validate

PORT = "examples.pddlstream_tamp"
pytestmark = pytest.mark.timeout(300)
needs_checkout = pytest.mark.skipif(missing() is not None, reason=str(missing()))


def etamp(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return run_etamp(*args, env=env, timeout=240)


def test_without_a_checkout_the_port_says_where_it_looked(tmp_path: Path) -> None:
    res = etamp("plan", "--package", PORT, "--problem-name", "mirror", env={ENV: str(tmp_path / "none")})
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"no PDDLStream checkout at {tmp_path / 'none'}" in res.stderr and ENV in res.stderr


@needs_checkout
def test_the_port_is_pddlstreams_own_files_and_functions() -> None:
    from domains.package import load
    from domains.package_eval import PackageWorld
    from domains.package_problem import python_problem
    from examples.pddlstream_checkout import example_module

    pkg = load(PORT)
    example = home() / "examples" / "continuous_tamp"
    assert pkg.domain_pddl == example / "domain.pddl" and pkg.stream_pddl == example / "stream.pddl"
    primitives = example_module("continuous_tamp", "primitives")
    assert list(pkg.problems) == [fn.__name__ for fn in primitives.PROBLEMS]  # mirror, tight, blocked, ...
    assert {"mirror", "tight", "blocked", "blocked_cost", "dual", "cook"} <= set(pkg.problems)
    text, values = python_problem(pkg, "mirror")  # run.py's create_problem(mirror(2))
    world = PackageWorld({"package": PORT, "problem": text, "values": values})
    assert world.streams["s-ik"].fn is primitives.inverse_kin_fn  # their function, wrapped, not rewritten
    assert world.streams["s-motion"].fn is primitives.plan_motion
    assert world.functions["dist"].__wrapped__ is primitives.distance_fn
    assert world.decisions == {"s-region": "continuous"}  # s-grasp is a from_fn: a transition
    assert pkg.info["t-region"].eager and pkg.info["t-region"].p_success == 0


@needs_checkout
@pytest.mark.parametrize("problem", ["mirror", "blocked_cost"])
def test_the_ports_problems_plan_and_replay(tmp_path: Path, problem: str) -> None:
    plan_and_validate(tmp_path, PORT, problem, timeout=240)


@needs_checkout
def test_cook_where_the_blocker_must_wait_for_the_goal_body(tmp_path: Path) -> None:
    """continuous_tamp's cook, seed 4: B stands on the table where A must end and no ground pose beside A is
    free, so A goes to the stove before B moves. The two failure hints ("move b before place(a)", "move a
    before place(b)") are at odds taken strictly; the newest strictly and the older weakly find the plan
    (it found none in 60 s before)."""
    plan = plan_and_validate(tmp_path, PORT, "cook", "--seed", "4", "--search-seed", "4", timeout=240)
    order = [(a["name"], a["symbols"][1]) for a in plan["actions"] if a["name"] in ("pick", "place")]
    assert order[-1] == ("place", "a") and ("place", "b") in order[:-1], order  # a ends after b moved
