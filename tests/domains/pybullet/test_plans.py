"""Hand-composed plans (stream call sequences, no search) checked by `etamp validate` (the independent
validator) and by the pybullet replay (the second opinion): the two must agree."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest

from domains.plan_file import PlanFile, build_plan_file
from domains.pybullet.compose import Composer, StreamFailed
from domains.pybullet.replay import validate_plan as replay_in_pybullet
from domains.registry import make_scene
from services.validator import Report
from services.validator import validate_plan as independent

REPO = Path(__file__).resolve().parents[3]


def validate_plan(plan) -> Report:
    """The independent validator's report; the pybullet replay must reach the same verdict."""
    report = independent(plan)
    second = replay_in_pybullet(plan)
    assert second.ok == report.ok, f"the checkers disagree:\n{report.text()}\n{second.text()}"
    return report


def texts(report: Report) -> list[str]:
    return [i.text() for i in report.issues]


def _transport(bodies: int, seed: int) -> PlanFile:
    c = Composer(make_scene("transport", bodies, seed), seed=seed)
    rest = [f"body{k}" for k in range(2, bodies + 1)]
    while rest:  # move the blockers in whatever order geometry allows
        for b in rest:
            try:
                c.transfer(b, "region2")
            except StreamFailed:
                continue
            rest.remove(b)
            break
        else:
            pytest.fail(f"no blocker of transport-{bodies} seed {seed} can be moved")
    c.transfer("body1", "region2")
    plan = c.plan_file()
    c.close()
    return plan


@pytest.fixture(scope="module")
def transport1() -> PlanFile:
    return _transport(1, 0)


@pytest.fixture(scope="module")
def transport2() -> PlanFile:
    return _transport(2, 1)


def test_transport1_plan_valid(transport1: PlanFile) -> None:
    assert [a.name for a in transport1.actions] == ["move_free", "pick", "move_holding", "place"]
    report = validate_plan(transport1)
    assert report.ok, report.text()
    assert report.states_checked > 100


def test_transport2_moves_body2_first_and_is_valid(transport2: PlanFile) -> None:
    picks = [a.values["b"] for a in transport2.actions if a.name == "pick"]
    assert picks == ["body2", "body1"]
    report = validate_plan(transport2.model_dump())
    assert report.ok, report.text()


def test_transport2_without_moving_body2_cannot_be_composed() -> None:
    c = Composer(make_scene("transport", 2, 1))
    with pytest.raises(StreamFailed, match="no grasp of body1"):
        c.transfer("body1", "region2")


def test_plan_file_round_trip(tmp_path: Path, transport2: PlanFile) -> None:
    path = tmp_path / "plan.json"
    transport2.save(path)
    again = PlanFile.load(path)
    assert again == transport2
    assert again.robot_dof == 7 and again.scene["family"] == "transport"
    assert all(a.trajectory for a in again.actions)
    assert again.cost > 0


def test_corrupted_trajectory_fails(transport2: PlanFile) -> None:
    bad = copy.deepcopy(transport2.model_dump())
    # drive the arm of the first free motion down through region1's slab
    move = bad["actions"][0]
    mid = list(move["trajectory"][-1])
    mid[1] += 0.9  # shoulder forward and down
    move["trajectory"].insert(len(move["trajectory"]) - 1, mid)
    report = validate_plan(bad)
    assert not report.ok and any(i.kind == "collision" for i in report.issues), report.text()


def test_discontinuous_plan_fails(transport1: PlanFile) -> None:
    bad = copy.deepcopy(transport1.model_dump())
    bad["actions"][2]["trajectory"][0] = [v + 0.05 for v in bad["actions"][2]["trajectory"][0]]
    report = validate_plan(bad)
    assert not report.ok and any(i.kind == "continuity" and i.action == 2 for i in report.issues), (
        report.text()
    )


def test_goal_not_reached_fails(transport1: PlanFile) -> None:
    short = build_plan_file(transport1.scene, transport1.bound_actions()[:2])
    report = validate_plan(short)
    assert not report.ok and any("On" in i and "does not hold" in i for i in texts(report))


def test_wrong_grasp_fails(transport1: PlanFile) -> None:
    bad = copy.deepcopy(transport1.model_dump())
    pick = bad["actions"][1]
    pick["values"]["p"] = [pick["values"]["p"][0] + 0.03, *pick["values"]["p"][1:]]
    report = validate_plan(bad)
    assert not report.ok and any("not at the pose it is picked from" in i for i in texts(report))


def test_regrasp_plan_valid() -> None:
    c = Composer(make_scene("regrasp", 1, 0), seed=0)
    p = c.state["bodies"]["body1"]
    c.call("test-visible", "body1", p, "camera")
    c.act("detect-body", "body1", p, "camera")
    top, _ = c.pick("body1")
    assert top["name"] == "top"
    for _ in range(10):
        state, n = c.state, len(c.actions)
        try:
            pose = c.place("body1", "table", top)
            c.call("test-visible", "body1", pose, "camera")
            c.act("detect-body", "body1", pose, "camera")
            side, _ = c.pick("body1", c.model.grasps("body1")[1])
            c.place("body1", "shelf", side)
            break
        except StreamFailed:
            c.state, c.actions = state, c.actions[:n]
    plan = c.plan_file()
    report = validate_plan(plan)
    assert report.ok, report.text()
    assert [a.name for a in plan.actions].count("pick") == 2
    # skipping the detection of the regrasp pose is caught
    bad = plan.model_dump()
    bad["actions"] = [a for k, a in enumerate(bad["actions"]) if not (a["name"] == "detect-body" and k > 0)]
    assert any("picked before camera detected it" in i for i in texts(validate_plan(bad)))


def test_cook2_plan_valid() -> None:
    c = Composer(make_scene("cook", 2, 0), seed=0)
    for b in ("body1", "body2"):
        c.transfer(b, "sink")
        c.act("clean", b, "sink")
        c.transfer(b, "stove")
        c.act("cook", b, "stove")
    plan = c.plan_file()
    assert plan.robot_dof == 10
    report = validate_plan(plan)
    assert report.ok, report.text()
    # cooking before cleaning is caught
    bad = plan.model_dump()
    bad["actions"] = [a for a in bad["actions"] if not (a["name"] == "clean" and a["values"]["b"] == "body2")]
    assert any("before it was cleaned" in i for i in texts(validate_plan(bad)))


def test_validate_cli(tmp_path: Path, transport1: PlanFile) -> None:
    good = tmp_path / "good.json"
    transport1.save(good)
    bad = tmp_path / "bad.json"
    data = transport1.model_dump()
    data["actions"] = data["actions"][:2]
    bad.write_text(json.dumps(data))
    # like the `etamp` console script (services.cli:main); `python -m services.cli` would make a second
    # CliError class in __main__ that the dispatcher does not catch
    cmd = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())", "validate"]
    ok = subprocess.run([*cmd, str(good)], cwd=REPO, capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.startswith("VALID"), ok.stdout + ok.stderr
    no = subprocess.run([*cmd, str(bad)], cwd=REPO, capture_output=True, text=True)
    assert no.returncode == 1 and "INVALID" in no.stdout and "does not hold" in no.stdout
    missing = subprocess.run([*cmd, str(tmp_path / "none.json")], cwd=REPO, capture_output=True, text=True)
    assert missing.returncode == 2 and "no such plan file" in missing.stderr
    as_json = subprocess.run([*cmd, str(bad), "--json"], cwd=REPO, capture_output=True, text=True)
    out = json.loads(as_json.stdout)
    assert as_json.returncode == 1 and not out["ok"] and out["issues"][0]["kind"] == "goal", as_json.stdout
    second = subprocess.run([*cmd, str(good), "--pybullet"], cwd=REPO, capture_output=True, text=True)
    assert second.returncode == 0 and "second opinion (pybullet replay): VALID" in second.stdout, (
        second.stdout
    )


def test_validate_cli_reports_a_disagreement(tmp_path: Path, transport1: PlanFile) -> None:
    # values.t.path contradicts the trajectory: only the independent validator reads both
    data = transport1.model_dump()
    data["actions"][0]["values"]["t"]["path"][-1][0] += 0.3
    path = tmp_path / "contradicts.json"
    path.write_text(json.dumps(data))
    cmd = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())", "validate"]
    res = subprocess.run([*cmd, str(path), "--pybullet"], cwd=REPO, capture_output=True, text=True)
    assert res.returncode == 3, res.stdout + res.stderr
    assert "contradicts itself" in res.stdout and "one of them has a bug" in res.stderr


def test_release_in_mid_air_fails(transport1: PlanFile) -> None:
    bad = copy.deepcopy(transport1.model_dump())
    place = bad["actions"][3]
    place["values"]["p"] = [
        *place["values"]["p"][:2],
        place["values"]["p"][2] + 0.05,
        place["values"]["p"][3],
    ]
    issues = texts(validate_plan(bad))
    assert any("resting on no region: it floats 50.0 mm above table2" in i for i in issues), issues
    assert any("the hand releases body1 50.0 mm" in i for i in issues), issues


def test_failed_plan_file_is_not_replayed(transport1: PlanFile) -> None:
    failed = build_plan_file(transport1.scene, [], status="failed", reason="budget exhausted")
    report = validate_plan(failed)
    assert not report.ok and "budget exhausted" in report.issues[0].text()
