"""Recordings of real plans (hand-composed from the pybullet streams), checked against the workers' world.

The recording's forward kinematics (visual Panda URDF, its own pybullet client) must put the hand and the
held body where ``domains.pybullet.world.World`` (the stripped URDF the streams plan with) puts them.
"""

from __future__ import annotations

import numpy as np
import pytest

from domains.plan_file import PlanFile
from domains.pybullet.compose import Composer
from domains.pybullet.world import World
from domains.registry import make_scene
from domains.scene import Scene, scene_to_json
from services.recording import JobRecording, read_recording
from tests.validator.validate_support import assert_valid


def _by_time(rows):
    return {round(t, 6): np.array(v[0]) for t, v in rows}


@pytest.fixture(scope="module")
def transport1() -> PlanFile:
    c = Composer(make_scene("transport", 1, 0), seed=0)
    c.transfer("body1", "region2")
    plan = c.plan_file()
    c.close()
    assert_valid(plan)
    return plan


@pytest.fixture(scope="module")
def cook1() -> PlanFile:
    c = Composer(make_scene("cook", 2, 0), seed=0)
    c.transfer("body1", "sink")
    c.act("clean", "body1", "sink")
    plan = c.plan_file()
    c.close()
    assert_valid(
        plan.model_copy(update={"scene": {**plan.scene, "goal": [["Cleaned", "body1"]]}})
    )  # half of cook
    return plan


def _record(tmp_path, plan: PlanFile, name: str):
    path = tmp_path / f"{name}.rrd"
    with JobRecording(path, name) as rec:
        rec.world(Scene.model_validate(plan.scene))  # a pydantic Scene works as well as its dict
        rec.plan(plan)  # and a PlanFile as well as its dict
    assert rec.errors == 0
    return read_recording(path)


@pytest.mark.parametrize("which", ["transport1", "cook1"])
def test_hand_and_held_body_match_the_workers_world(tmp_path, request, which):
    plan: PlanFile = request.getfixturevalue(which)
    content = _record(tmp_path, plan, which)
    scene = Scene.model_validate(plan.scene)
    hand = _by_time(content.column("world/robot/panda_grasptarget", "Transform3D:translation", "plan"))
    times = sorted(hand)
    world = World(scene)
    try:
        # every waypoint of every trajectory appears as a frame; compare the hand at each of them
        frames = iter(times)
        t = next(frames)
        checked = 0
        for action in plan.actions:
            for q in action.trajectory or []:
                world.set_conf(q)
                expected = np.array(world.hand_pose()[0])
                while np.linalg.norm(hand[t] - expected) > 1e-4:  # frames between waypoints are skipped
                    t = next(frames)
                checked += 1
        assert checked == sum(len(a.trajectory or []) for a in plan.actions)
    finally:
        world.close()
    # body1 is carried from its start to where the place put it, and its recorded path is continuous
    body = content.column("world/bodies/body1", "Transform3D:translation", "plan")
    start = np.array(body[0][1][0])
    end = np.array(body[-1][1][0])
    place = next(a for a in plan.actions if a.name == "place")
    assert start == pytest.approx(scene.body("body1").pose[:3], abs=1e-6)
    assert end == pytest.approx(place.values["p"][:3], abs=2e-3)
    steps = np.linalg.norm(np.diff(np.array([v[0] for _, v in body]), axis=0), axis=1)
    assert steps.max() < 0.06  # no teleporting: the body follows the hand frame by frame
    texts = [v[0] for _, v in content.column("log/plan", "TextLog:text", "plan")]
    assert [t.split(": ", 1)[1].split("(")[0] for t in texts] == [a.name for a in plan.actions]
    # without symbolic arguments the plan file's object names stand in: "1: pick(body1)"
    assert all(("(body1" in t) == ("b" in a.values) for t, a in zip(texts, plan.actions, strict=True))


def test_scene_json_and_entities(tmp_path, cook1):
    content = _record(tmp_path, cook1, "cook-entities")
    scene = scene_to_json(Scene.model_validate(cook1.scene))
    for s in scene["surfaces"]:
        assert f"world/surfaces/{s['name']}" in content.entities
    for r in scene["regions"]:
        assert f"world/regions/{r['name']}" in content.entities
    for b in scene["bodies"]:
        assert f"world/bodies/{b['name']}/geometry" in content.entities
    platform = content.column("world/robot/platform", "Transform3D:translation", "plan")
    assert len({tuple(np.round(v[0], 4)) for _, v in platform}) > 10  # the base drives
