"""Pure parts of the recording: tree throttling, mesh simplification, forward kinematics, plan frames."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from services.recording.meshes import box_mesh, read_obj, simplify
from services.recording.plan import densify
from services.recording.robot import Kinematics, link_visuals, panda_urdf, quat_mul, quat_rotate, yaw_quat
from services.recording.tree import KIND_COLORS, TreeMirror, node_color


def test_tree_mirror_snapshots_on_growth_or_after_max_interval():
    tree = TreeMirror(min_interval_s=0.1, max_interval_s=2.0, growth=0.6)
    tree.add(0, None, "root", "root")
    assert tree.due(0.0)
    tree.snapshot(0.0)
    tree.add(1, 0, "decision", "sample-pose")
    assert not tree.due(0.05)  # too soon
    assert tree.due(0.2)  # 2 nodes >= 1 * 1.6
    tree.snapshot(0.2)
    tree.add(2, 0, "transition", "ik")
    assert not tree.due(0.5)  # 3 < 2 * 1.6 and not yet 2 s
    tree.update(1, 5, 0.3)
    assert tree.due(2.3)  # changed, and 2 s since the last snapshot
    snap = tree.snapshot(2.3)
    assert snap.node_ids == ["0", "1", "2"] and snap.edges == [("0", "1"), ("0", "2")]
    assert snap.colors == [
        node_color("root", 0.0),
        node_color("decision", 0.3),
        node_color("transition", 0.0),
    ]
    assert snap.labels[1] == "sample-pose\nN=5 V=0.30" and snap.radii[1] > snap.radii[0]
    assert not tree.due(10.0)  # nothing changed since


def test_node_colour_is_the_kind_shaded_by_the_value():
    blue = KIND_COLORS["decision"]
    pale, deep, plan = node_color("decision", 0.0), node_color("decision", 0.2), node_color("decision", 1.15)
    assert deep == blue and node_color("decision", 0.5) == blue  # failures saturate at the deepest reward
    assert all(p > d for p, d in zip(pale, deep, strict=True))  # paler: nearer white
    assert all(x < d for x, d in zip(plan, deep, strict=True))  # a plan below: darker
    assert node_color("decision", 0.1) not in (pale, deep)  # a shade in between
    assert node_color("mystery", 0.2) != deep  # unknown kinds are grey


def test_a_nodes_colour_follows_its_value_in_the_next_snapshot():
    tree = TreeMirror(min_interval_s=0.0)
    tree.add(0, None, "root", "root")
    tree.add(1, 0, "transition", "ik")
    assert tree.snapshot(0.0).colors[1] == node_color("transition", 0.0)
    tree.update(1, 3, 1.12)
    assert tree.snapshot(1.0).colors[1] == node_color("transition", 1.12)


def test_tree_mirror_caps_what_it_shows_but_counts_everything():
    tree = TreeMirror(max_nodes=10)
    for i in range(25):
        tree.add(i, None if i == 0 else i - 1, "decision", str(i))
    snap = tree.snapshot(0.0)
    assert snap.total_nodes == 25 and len(snap.node_ids) == 10 and len(snap.edges) == 9


def test_simplify_keeps_the_shape_and_drops_vertices():
    obj = Path(panda_urdf()).parent / "meshes" / "visual" / "link3.obj"
    full = read_obj(obj)
    small = simplify(full, 0.005)
    assert len(small.positions) < 0.6 * len(full.positions)
    assert np.allclose(small.positions.min(0), full.positions.min(0), atol=0.006)
    assert np.allclose(small.positions.max(0), full.positions.max(0), atol=0.006)
    assert small.triangles.max() < len(small.positions)
    assert np.allclose(np.linalg.norm(small.normals, axis=1), 1.0, atol=1e-5)
    greys = {tuple(np.round(c, 2)) for c in small.colors}
    assert (1.0, 1.0, 1.0) in greys and (0.25, 0.25, 0.25) in greys  # the Panda's white and dark bands


def test_box_normals_point_outwards():
    box = box_mesh((1.0, 2.0, 3.0))
    assert np.all(np.sum(box.normals * box.positions, axis=1) > 0)


def test_every_panda_visual_mesh_exists():
    visuals = link_visuals(panda_urdf())
    assert {"panda_link0", "panda_link6", "panda_hand", "panda_leftfinger", "panda_rightfinger"} <= set(
        visuals
    )
    assert all(Path(v.mesh).exists() for vs in visuals.values() for v in vs)
    right = visuals["panda_rightfinger"][0]
    assert right.quat == pytest.approx([0, 0, 1, 0], abs=1e-6)  # rpy 0 0 pi


def test_forward_kinematics_follow_the_base_pose():
    q = [0.3, -0.5, 0.2, -2.0, 0.1, 1.7, 0.5]
    with Kinematics("panda") as at_origin, Kinematics("panda", base=(0.4, -0.2, 0.1, 1.0)) as moved:
        names, p0, q0 = at_origin.link_poses(q)
        _, p1, q1 = moved.link_poses(q)
    assert names[0] == "panda_link0" and p0[1] == pytest.approx([0, 0, 0.333], abs=1e-6)
    base_q = yaw_quat(1.0)
    assert np.allclose(p1, np.array([0.4, -0.2, 0.1]) + quat_rotate(base_q, p0), atol=1e-9)
    assert np.allclose(q1, quat_mul(base_q, q0), atol=1e-9)
    with pytest.raises(ValueError, match="7 values"):
        at_origin.link_poses([0.0])


def test_densify_bounds_the_step_and_keeps_the_waypoints():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.1]])
    frames = densify(path, 0.25, mobile=False)
    assert np.allclose(frames[0], path[0]) and np.allclose(frames[-1], path[-1])
    steps = np.abs(np.diff(np.array(frames), axis=0)).max(axis=1)
    assert steps.max() <= 0.25 + 1e-12 and len(frames) == 1 + 4 + 1
    base = densify(np.array([[0.0, 0.0, 0.0], [3.0, 4.0, math.pi / 8]]), 0.5, mobile=True)
    assert len(base) == 1 + 10  # 5 m of travel in 0.5 m steps (the yaw turns less than 0.5 rad)
