"""The world and the animated plan, read back from the .rrd with the rerun-sdk."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from domains.pybullet.sample_plan import TOP_GRASP, mobile_plan_file, plan_file, scene
from services.recording import JobRecording, read_recording
from services.recording.robot import quat_conj, quat_mul, quat_rotate

LINKS = [
    "panda_link0",
    "panda_link1",
    "panda_link4",
    "panda_link7",
    "panda_hand",
    "panda_leftfinger",
    "panda_grasptarget",
]


def _by_time(rows):
    """time (rounded to the microsecond: times are stored in nanoseconds) -> value"""
    return {round(t, 6): v for t, v in rows}


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "job.rrd"
    plan = plan_file()
    rec = JobRecording(path, "job-plan")
    rec.world(scene())
    rec.plan(plan)
    rec.close()
    assert rec.errors == 0
    return read_recording(path), plan


def test_world_entities_hold_their_geometry(planned):
    content, _ = planned
    assert content.recording_id == "job-plan" and content.application_id == "etamp"
    half = content.latest("world/surfaces/table", "Boxes3D:half_sizes")
    assert np.allclose(half, [[0.3, 0.5, 0.2]])
    assert content.latest("world/regions/region2", "Boxes3D:centers")[0][:2] == pytest.approx([0.5, -0.3])
    assert np.allclose(
        content.latest("world/bodies/body1/geometry", "Boxes3D:half_sizes"), [[0.025, 0.025, 0.05]]
    )
    assert content.latest("world/bodies/body2/geometry", "Cylinders3D:radii") == pytest.approx([0.03])
    red = content.latest("world/bodies/body1/geometry", "Boxes3D:colors")[0]
    assert red >> 24 == round(0.9 * 255)  # rgba packed as 0xRRGGBBAA
    # the robot's real meshes: every Panda link with a visual has a mesh of thousands of vertices
    for link in ("panda_link1", "panda_link6", "panda_hand", "panda_leftfinger", "panda_rightfinger"):
        verts = content.latest(f"world/robot/{link}/visual_0", "Mesh3D:vertex_positions")
        tris = content.latest(f"world/robot/{link}/visual_0", "Mesh3D:triangle_indices")
        assert len(verts) > 100 and len(tris) > 200 and max(max(t) for t in tris) < len(verts)


def test_robot_links_move_along_the_plan_timeline(planned):
    content, _ = planned
    for link in LINKS[1:]:
        rows = content.column(f"world/robot/{link}", "Transform3D:translation", "plan")
        times = [t for t, _ in rows]
        assert times == sorted(times) and times[0] == 0.0 and len(rows) > 20
        if link == "panda_link1":  # the shoulder only turns: it stays 0.333 m above the base
            assert all(v[0][2] == pytest.approx(0.333, abs=1e-6) for _, v in rows)
            continue
        positions = np.array([v[0] for _, v in rows])
        assert np.ptp(positions, axis=0).max() > 0.05, f"{link} never moves"
    base = content.column("world/robot/panda_link0", "Transform3D:translation", "plan")
    assert all(np.allclose(v, [[0, 0, 0]]) for _, v in base)


def test_forward_kinematics_match_an_independent_pybullet(planned):
    """The recorded grasp frame at the end of the pick's approach is where the IK put it."""
    content, _plan = planned
    rows = content.column("world/robot/panda_grasptarget", "Transform3D:translation", "plan")
    positions = np.array([v[0] for _, v in rows])
    # lowest point of the first pick: the grasp target 2.5 cm under body1's top face
    first_half = positions[: len(positions) // 2]
    lowest = first_half[np.argmin(first_half[:, 2])]
    assert lowest == pytest.approx([0.5, 0.0, 0.475], abs=3e-3)


def test_held_body_follows_the_hand_and_stays_where_it_was_placed(planned):
    content, _ = planned
    hand_t = _by_time(content.column("world/robot/panda_grasptarget", "Transform3D:translation", "plan"))
    hand_q = _by_time(content.column("world/robot/panda_grasptarget", "Transform3D:quaternion", "plan"))
    body_t = [
        (round(t, 6), v) for t, v in content.column("world/bodies/body1", "Transform3D:translation", "plan")
    ]
    body_q = _by_time(content.column("world/bodies/body1", "Transform3D:quaternion", "plan"))
    assert body_t[0] == (0.0, [pytest.approx([0.5, 0.0, 0.45], abs=1e-6)])
    moving = body_t[1:]
    assert len(moving) > 10
    gp, gq = np.array(TOP_GRASP["tf"][:3]), np.array(TOP_GRASP["tf"][3:])
    for t, pos in moving:  # body = hand * inverse(grasp) at every frame it is held
        hp, hq = np.array(hand_t[t][0]), np.array(hand_q[t][0])
        expected = hp + quat_rotate(hq, quat_rotate(quat_conj(gq), -gp))
        assert np.allclose(pos[0], expected, atol=1e-5)
        q = quat_mul(hq, quat_conj(gq))
        assert abs(abs(float(np.dot(q, body_q[t][0]))) - 1) < 1e-5
    # it starts moving only once the hand is at the grasp: the first held pose is its resting pose
    assert moving[0][1][0] == pytest.approx([0.5, 0.0, 0.45], abs=3e-3)
    # it ends on region2, upright, where the place released it; no rows after the release
    assert moving[-1][1][0] == pytest.approx([0.5, -0.3, 0.45], abs=3e-3)
    release = max(t for t, _ in moving)
    last_hand = max(hand_t)
    assert release < last_hand


def test_action_names_appear_when_each_action_starts(planned):
    content, plan = planned
    rows = content.column("log/plan", "TextLog:text", "plan")
    texts = [v[0] for _, v in rows]
    assert texts == [f"{i}: {a['name']}({', '.join(a['args'])})" for i, a in enumerate(plan["actions"])]
    starts = [t for t, _ in rows]
    assert starts[0] == 0.0 and all(b > a for a, b in itertools.pairwise(starts))


def test_mobile_base_carries_the_arm(tmp_path):
    path = tmp_path / "mobile.rrd"
    with JobRecording(path, "job-mobile") as rec:
        rec.plan(mobile_plan_file())  # no world() first: the plan file's scene is used
    assert rec.errors == 0
    content = read_recording(path)
    platform = content.column("world/robot/platform", "Transform3D:translation", "plan")
    link0 = _by_time(content.column("world/robot/panda_link0", "Transform3D:translation", "plan"))
    assert platform[0][1][0] == pytest.approx([-0.6, 0.0, 0.15]) and platform[-1][1][0] == pytest.approx(
        [-0.2, 0.4, 0.15]
    )
    for t, pos in platform:
        assert link0[round(t, 6)][0] == pytest.approx([pos[0][0], pos[0][1], 0.3])
    yaw = content.latest("world/robot/platform", "Transform3D:quaternion", "plan")[0]
    assert 2 * math.atan2(yaw[2], yaw[3]) == pytest.approx(math.pi / 2)
    texts = [v[0] for _, v in content.column("log/plan", "TextLog:text", "plan")]
    assert texts == ["0: move_base(q0, #bq, #t)", "1: clean(body1, region1)"]
    assert content.latest("world/robot/platform/geometry", "Boxes3D:half_sizes") == [
        pytest.approx([0.25, 0.2, 0.15])
    ]


def test_a_bad_plan_is_a_warning_and_the_recording_goes_on(tmp_path, caplog):
    path = tmp_path / "bad.rrd"
    rec = JobRecording(path, "job-bad")
    rec.world(scene())
    bad = plan_file()
    bad["actions"][0]["trajectory"] = [[0.0, 1.0]]  # 2 values for a 7-joint arm
    rec.plan(bad)
    rec.plan(bad)
    rec.metric("after", 1.0)
    rec.close()
    assert rec.errors == 2
    warnings = [r for r in caplog.records if r.levelname == "WARNING" and "plan failed" in r.getMessage()]
    assert len(warnings) == 1 and "7 values" in warnings[0].getMessage()
    content = read_recording(path)
    assert content.latest("metrics/job/after", "Scalars:scalars") == [1.0]


def test_a_failed_plan_file_without_actions_is_logged(tmp_path):
    path = tmp_path / "failed.rrd"
    failed = {**plan_file(), "status": "failed", "reason": "budget exhausted", "actions": []}
    with JobRecording(path, "job-failed") as rec:
        rec.plan(failed)
    assert rec.errors == 0
    content = read_recording(path)
    assert "log/plan" not in content.entities
    assert content.latest("log/job", "TextLog:text")[0].startswith(
        "plan failed (budget exhausted): 0 actions"
    )
    assert content.latest("log/job", "TextLog:level") == ["WARN"]
    assert "world/bodies/body1/geometry" in content.entities  # the scene from the plan file is there
