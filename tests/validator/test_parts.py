"""The validator's pieces: URDF reading, forward kinematics (against pybullet's, as a cross-check),
interpolation, the allow-list, ray casting, support and the plan reader's errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from services.validator import validate_plan
from services.validator.plan import PlanFormatError, read_plan
from services.validator.replay import robot_model
from services.validator.robot import GRASP_FRAME
from services.validator.sweep import interpolate
from services.validator.urdf import UrdfError, parse_urdf
from services.validator.visibility import in_view, ray_entry, visible
from services.validator.world import make_body, make_surface, resting_region
from tests.validator.mutation_support import fixture


@pytest.mark.parametrize("kind", ["panda", "mobile_panda"])
def test_forward_kinematics_matches_pybullet(kind: str) -> None:
    import pybullet as p

    from domains.pybullet.world import World
    from domains.registry import make_scene

    robot = robot_model(kind)
    world = World(make_scene("cook" if kind == "mobile_panda" else "transport", 1, 0))
    rng = np.random.default_rng(0)
    confs = [
        ([0.3, -0.2, 0.7] if robot.mobile else []) + list(rng.uniform(world.lower, world.upper))
        for _ in range(10)
    ]
    frames = robot.forward(np.array(confs), world.scene.robot.base)
    for n, q in enumerate(confs):
        world.set_conf(q, follow=False)
        for link in range(p.getNumJoints(world.robot, physicsClientId=world.cid)):
            name = p.getJointInfo(world.robot, link, physicsClientId=world.cid)[12].decode()
            state = p.getLinkState(
                world.robot, link, computeForwardKinematics=True, physicsClientId=world.cid
            )
            assert np.allclose(frames[name][n][:3, 3], state[4], atol=1e-6), (kind, name)
            rot = np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            assert np.allclose(frames[name][n][:3, :3], rot, atol=1e-6), (kind, name)
    world.close()


def test_the_panda_model_from_its_urdf() -> None:
    robot = robot_model("panda")
    assert robot.dof == 7 and robot.joint_names[-1] == "panda_joint7"
    assert robot.upper[6] == pytest.approx(2.9671) and robot.lower[3] == pytest.approx(-3.1416)
    # link8 has no geometry: the hand's neighbour is link7; the two fingers are not each other's
    assert ("panda_hand", "panda_link7") in robot.adjacent and (
        "panda_leftfinger",
        "panda_rightfinger",
    ) not in robot.adjacent
    assert len(robot.adjacent) == 10 and len(robot.geometric_links) == 11
    mobile = robot_model("mobile_panda")
    assert mobile.dof == 10 and ("mobile_base", "panda_link0") in mobile.adjacent


def test_urdf_errors_name_the_element() -> None:
    with pytest.raises(UrdfError, match="not XML"):
        parse_urdf("<robot", "/tmp")
    bad = (
        '<robot name="r"><link name="a"/><joint name="j" type="fixed"><parent link="a"/><child link="b"/>'
        "</joint></robot>"
    )
    with pytest.raises(UrdfError, match="joint j names unknown link 'b'"):
        parse_urdf(bad, "/tmp")


def test_interpolate_bounds_the_step_and_keeps_the_waypoints() -> None:
    path = [[0.0, 0.0], [0.1, -0.35], [0.1, -0.35], [0.5, 0.0]]
    dense = interpolate(path, 0.01)
    assert np.max(np.abs(np.diff(dense, axis=0))) <= 0.01 + 1e-12
    for w in path:
        assert np.min(np.max(np.abs(dense - w), axis=1)) < 1e-12
    assert len(dense) == 1 + 35 + 1 + 40


def test_start_configurations_are_free_and_the_grasp_frame_is_known() -> None:
    robot = robot_model("panda")
    frames = robot.forward(np.array([[0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.785]]), (0.0, 0.0, 0.0, 0.0))
    assert frames[GRASP_FRAME][0][2, 2] < -0.99  # at home the hand points down


def _box(name: str, size, pose, kind: str = "body"):
    from services.validator.plan import BodyInfo, SurfaceInfo

    return (
        make_body(BodyInfo(name, "box", size, pose))
        if kind == "body"
        else make_surface(SurfaceInfo(name, size, pose))
    )


def test_rays_enter_boxes_and_cylinders() -> None:
    from services.validator.plan import BodyInfo

    box = _box("b", (0.2, 0.2, 0.2), (0.0, 0.0, 0.0, 0.3))
    assert ray_entry(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0]), box) == pytest.approx(0.9)
    assert ray_entry(np.array([1.0, 1.0, 1.0]), np.array([0.0, 0.0, -1.0]), box) is None
    cyl = make_body(BodyInfo("c", "cylinder", (0.2, 0.2, 0.4), (0.0, 0.0, 0.0, 0.0)))
    assert ray_entry(np.array([-1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), cyl) == pytest.approx(0.9)
    assert ray_entry(np.array([-1.0, 0.095, 0.0]), np.array([1.0, 0.0, 0.0]), cyl) is not None
    assert ray_entry(np.array([-1.0, 0.105, 0.0]), np.array([1.0, 0.0, 0.0]), cyl) is None


def test_visibility_sees_the_drawer_body_and_not_under_the_shelf() -> None:
    plan = read_plan(fixture("regrasp.json"))
    scene = plan.scene
    body = make_body(scene.bodies["body1"])
    others = [make_surface(s) for s in scene.surfaces.values()]
    assert scene.camera is not None and visible(scene.camera, body, others)[0]
    shelf = scene.regions["shelf"]
    body.place(
        np.array(
            [[1, 0, 0, shelf.center[0]], [0, 1, 0, shelf.center[1]], [0, 0, 1, 0.25 + 0.075], [0, 0, 0, 1.0]]
        )
    )
    seen, why = visible(scene.camera, body, others)
    assert not seen and "shelf_ceiling hides body1" in why
    assert not in_view(scene.camera, (5.0, 0.0, 0.0))


def test_resting_region_says_what_is_off() -> None:
    plan = read_plan(fixture("transport3.json"))
    body = make_body(plan.scene.bodies["body1"])
    pose = body.pose.copy()
    assert resting_region(plan.scene, body, pose)[0] == "region1"
    pose[2, 3] += 0.01
    region, why, near = resting_region(plan.scene, body, pose)
    assert region is None and why.startswith("floats 10.0 mm above table1") and near == "table1"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda p: p.pop("scene"), "plan file: missing 'scene'"),
        (lambda p: p["actions"][0].update(name="teleport"), "unknown action 'teleport'"),
        (lambda p: p["actions"][1]["values"].pop("g"), "values lack ['g']"),
        (lambda p: p["actions"][0]["trajectory"][0].pop(), "expected 7 numbers"),
        (lambda p: p["scene"]["bodies"][0].update(size=[0.05, 0.0, 0.08]), "every size must be positive"),
    ],
)
def test_a_malformed_plan_file_is_an_issue_naming_the_field(change, message: str) -> None:
    plan = fixture("transport3.json")
    change(plan)
    report = validate_plan(plan)
    assert not report.ok and message in report.issues[0].text(), report.text()
    with pytest.raises(PlanFormatError):
        read_plan(json.loads(json.dumps(plan)))


def test_an_unknown_robot_is_an_issue() -> None:
    plan = fixture("transport3.json")
    plan["scene"]["robot"]["kind"] = "ur5"
    report = validate_plan(plan)
    assert not report.ok and "unknown robot 'ur5'" in report.text()


def test_a_plan_without_start_says_what_it_assumed() -> None:
    plan = fixture("transport3.json")
    plan.pop("start")
    report = validate_plan(plan)
    assert report.ok and "does not say where the robot starts" in report.notes[0]
    plan = fixture("transport3.json")
    plan["start"] = [0.0, 0.3, 0.0, -2.2, 0.0, 1.6, 0.785]  # not where the first motion begins
    report = validate_plan(plan)
    assert not report.ok and report.issues[0].kind == "continuity" and report.issues[0].action == 0


def test_the_initial_scene_is_checked_too() -> None:
    plan = fixture("transport3.json")
    plan["scene"]["bodies"][1]["pose"][2] += 0.05  # body2 floats 5 cm above region1
    plan["scene"]["bodies"][2]["pose"][:2] = plan["scene"]["bodies"][0]["pose"][:2]  # body3 inside body1
    texts = [i.text() for i in validate_plan(plan).issues]
    assert any(t.startswith("initial state: body2 stands on nothing") for t in texts), texts
    assert any(t.startswith("initial state: body1 overlaps body3") for t in texts), texts
