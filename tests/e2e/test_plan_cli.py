"""`etamp plan` and `etamp validate` as a user runs them: real SymK, real pybullet, real OMPL."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from domains.registry import make_scene
from services.recording.readback import read_recording

REPO = Path(__file__).resolve().parents[2]
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]
pytestmark = pytest.mark.timeout(240)


def etamp(*args: str, timeout: float = 200) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([*ETAMP, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize(
    ("family", "bodies"), [("transport", 1), ("transport", 2), ("cook", 2), ("regrasp", 1)]
)
def test_plan_writes_a_plan_that_validates(tmp_path: Path, family: str, bodies: int) -> None:
    out = tmp_path / "plan.json"
    res = etamp("plan", family, "--bodies", str(bodies), "--seed", "1", "--budget", "120", "--out", str(out))
    assert res.returncode == 0, res.stdout + res.stderr
    assert "status: succeeded" in res.stdout
    plan = json.loads(out.read_text())
    assert plan["status"] == "succeeded" and plan["actions"] and plan["scene"]["family"] == family
    assert all(a["trajectory"] for a in plan["actions"] if a["name"].startswith("move"))
    check = etamp("validate", str(out))
    assert check.returncode == 0, check.stdout + check.stderr
    assert "VALID" in check.stdout


def test_two_body_transport_moves_the_blocker_first(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    res = etamp("plan", "transport", "--bodies", "2", "--seed", "2", "--out", str(out))
    assert res.returncode == 0, res.stdout + res.stderr
    picks = [a["args"][0] for a in json.loads(out.read_text())["actions"] if a["name"] == "pick"]
    assert picks[0] == "body2" and picks[-1] == "body1"  # Fig. 1b: the tall body2 must go first


def test_same_seed_gives_the_same_plan(tmp_path: Path) -> None:
    plans = []
    for i in range(2):
        out = tmp_path / f"plan{i}.json"
        res = etamp("plan", "transport", "--bodies", "2", "--seed", "5", "--out", str(out))
        assert res.returncode == 0, res.stderr
        plans.append([(a["name"], a["values"]) for a in json.loads(out.read_text())["actions"]])
    assert plans[0] == plans[1]


def test_custom_scene_plans(tmp_path: Path) -> None:
    scene = make_scene("transport", 1, seed=4).model_dump(mode="json")
    scene["family"] = "custom"
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(json.dumps(scene))
    out = tmp_path / "plan.json"
    res = etamp("plan", "custom", "--scene", str(scene_file), "--out", str(out))
    assert res.returncode == 0, res.stdout + res.stderr
    assert etamp("validate", str(out)).returncode == 0


def test_record_writes_the_search_tree_and_the_plan(tmp_path: Path) -> None:
    rrd, out = tmp_path / "run.rrd", tmp_path / "plan.json"
    res = etamp(
        "plan", "transport", "--bodies", "2", "--seed", "1", "--record", str(rrd), "--out", str(out), "--json"
    )
    assert res.returncode == 0, res.stderr
    outcome = json.loads(res.stdout)
    content = read_recording(rrd)
    assert content.complete
    nodes = content.latest("search/tree", "GraphNodes:node_ids")
    assert len(nodes) == outcome["stats"]["search"]["tree_nodes"]
    assert any(e.startswith("world/robot/") for e in content.entities)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["transport", "--k", "0"], "--k"),
        (["transport", "--bodies", "9"], "--bodies"),
        (["custom"], "--scene"),
        (["regrasp", "--bodies", "3"], "regrasp has exactly one body"),
    ],
)
def test_bad_flags_are_one_line_errors(args: list[str], message: str) -> None:
    res = etamp("plan", *args, timeout=60)
    assert res.returncode == 2
    assert message in res.stderr and "Traceback" not in res.stderr


def test_invalid_custom_scene_fails_with_a_reason(tmp_path: Path) -> None:
    scene = make_scene("transport", 2, seed=0).model_dump(mode="json")
    scene["family"] = "custom"
    scene["bodies"][1]["pose"] = list(scene["bodies"][0]["pose"])  # two bodies in one place
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(json.dumps(scene))
    res = etamp("plan", "custom", "--scene", str(scene_file), timeout=60)
    assert res.returncode == 2  # bad input (1 is for a well-formed task without a plan)
    assert "invalid task" in res.stderr and "overlap" in res.stderr and "Traceback" not in res.stderr


def test_four_body_transport_plans_past_the_first_batch(tmp_path: Path) -> None:
    # one body more than the paper: the feasible skeletons lie beyond the first top-k batch; the IK
    # failures of body1 name its blockers and the producer plans skeletons that move them first
    out = tmp_path / "plan.json"
    res = etamp(
        "plan", "transport", "--bodies", "4", "--seed", "1", "--budget", "120", "--out", str(out), "--json"
    )
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    outcome = json.loads(res.stdout)
    picks = [a["args"][0] for a in outcome["plan"]["actions"] if a["name"] == "pick"]
    assert picks[-1] == "body1" and {"body2", "body3", "body4"} <= set(picks[:-1])
    assert any("before pick(body1, p_body1)" in h for h in outcome["stats"]["search"]["hints"])
    check = etamp("validate", str(out))
    assert check.returncode == 0 and "VALID" in check.stdout, check.stdout + check.stderr


def test_a_goal_region_smaller_than_the_body_fails_at_once_naming_both(tmp_path: Path) -> None:
    scene = make_scene("transport", 1, seed=0).model_dump(mode="json")
    scene["family"] = "custom"
    for region in scene["regions"]:
        if region["name"] == "region2":
            region["size"] = [0.03, 0.03]  # body1 is 5 x 5 cm
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(scene))
    res = etamp("plan", "custom", "--scene", str(path), "--budget", "90", "--json")
    assert res.returncode == 1, res.stdout[-2000:] + res.stderr[-2000:]
    outcome = json.loads(res.stdout)
    assert outcome["status"] == "failed"
    assert (
        "sample-pose(body1, region2)" in outcome["reason"] and "does not fit in region2" in outcome["reason"]
    )
    assert outcome["stats"]["search"]["stopped_by"] == "unsolvable"
