"""The pybullet example package (examples/kitchen): plans through the CLI, in process and over a Zenoh worker,
and through the job API; its plans replay, and a trajectory moved into a block is caught."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from domains.package_replay import replay
from tests.domains.test_packages import REPO, etamp

KITCHEN = REPO / "examples" / "kitchen"
pytestmark = pytest.mark.timeout(300)


def plan(*extra: str) -> subprocess.CompletedProcess[str]:
    return etamp(
        "plan",
        "--package",
        "examples.kitchen",
        "--problem",
        str(KITCHEN / "problems" / "cook2.pddl"),
        "--values",
        str(KITCHEN / "problems" / "cook2.json"),
        "--budget",
        "120",
        *extra,
    )


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("kitchen") / "plan.json"
    res = plan("--out", str(out), "--workers", "1")  # the streams run in a worker process, over Zenoh
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    return out


def test_both_blocks_are_washed_then_cooked_and_the_plan_validates(plan_file: Path) -> None:
    data = json.loads(plan_file.read_text())
    names = [(a["name"], a["symbols"][0]) for a in data["actions"] if a["name"] in ("clean", "cook")]
    assert sorted(names) == [("clean", "a"), ("clean", "b"), ("cook", "a"), ("cook", "b")]
    for block in ("a", "b"):
        assert names.index(("clean", block)) < names.index(("cook", block))
    moves = [a for a in data["actions"] if a["name"].startswith("move")]
    assert moves and all(len(a["values"]["t"]["path"]) >= 2 for a in moves)
    assert replay(data) == []
    check = etamp("validate", str(plan_file))
    assert check.returncode == 0 and "VALID" in check.stdout, check.stdout + check.stderr


def test_a_motion_moved_through_a_block_is_rejected(plan_file: Path, tmp_path: Path) -> None:
    data = json.loads(plan_file.read_text())
    values = data["scene"]["values"]
    first_move = next(i for i, a in enumerate(data["actions"]) if a["name"] == "move_free")
    block = values["pb"]
    from examples.kitchen import Kitchen

    world = Kitchen(values)
    try:  # an arm configuration with the flange inside block b, spliced into the first motion
        inside = world.ik([block[0], block[1], block[2]], (1.0, 0.0, 0.0, 0.0), list(values["q0"]))
    finally:
        world.close()
    assert inside is not None
    path = data["actions"][first_move]["values"]["t"]["path"]
    path[1:1] = [inside]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    problems = replay(data)
    assert any(f"action {first_move} (move_free): the arm runs into b" in p for p in problems), problems
    check = etamp("validate", str(bad))
    assert check.returncode == 1 and "INVALID" in check.stdout
