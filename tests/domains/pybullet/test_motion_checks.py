"""The streams' checks and paths: inverse kinematics in both modes, each state checked in full once, the
base's paths around the grown footprints (pure geometry), and base motions that go around a counter."""

from __future__ import annotations

import itertools
import math

import numpy as np

from domains.pybullet import base_paths, motion
from domains.pybullet.backend import PybulletBackend
from domains.pybullet.streams.kinematics import both_modes
from domains.pybullet.validity import BASE_COLUMNS, Validity, arm_columns
from domains.registry import make_model, make_scene
from domains.scene import scene_to_json
from services.planner.evaluation import EvalRequest
from tests.domains.pybullet.broadphase_support import assert_cleared_states_pass


def _ik(backend, world, scene, body: str):
    state = make_model(scene).initial_state()
    pose = state["bodies"][body]
    grasp = next(c[0] for c in make_model(scene).discrete_choices("sample-grasp", [body, pose], state))
    ik = backend.evaluate(world, EvalRequest("inverse-kinematics", (body, pose, grasp), state, 1, 1))
    assert ik.ok, ik.reason
    return state, pose, grasp, ik.outputs[0]


def test_ik_paths_in_both_modes_clear_only_free_states() -> None:
    backend = PybulletBackend()
    rng = np.random.default_rng(7)
    for family in ("transport", "cook"):
        scene = make_scene(family, 3, 4)
        world = backend.build_world(scene_to_json(scene))
        try:
            cleared = 0
            for body in ("body1", "body2", "body3"):
                try:
                    state, pose, grasp, (_q, t) = _ik(backend, world, scene, body)
                except AssertionError:
                    continue  # blocked in this scene: another body serves
                world.set_state(state)
                valid = both_modes(world, body, pose, grasp)
                states = motion.dense(t["path"])
                noisy = states.copy()
                cols = arm_columns(world)
                noisy[:, cols] += rng.normal(0, 0.02, (len(states), len(cols)))
                cleared += assert_cleared_states_pass(world, valid, states[0].tolist(), noisy)
            assert cleared > 30  # the cheap checks did clear states
        finally:
            world.close()


def test_each_state_is_checked_in_full_once() -> None:
    backend = PybulletBackend()
    scene = make_scene("transport", 1, 0)
    world = backend.build_world(scene_to_json(scene))
    try:
        state, pose, grasp, (_q, t) = _ik(backend, world, scene, "body1")
        world.set_state(state)
        valid = both_modes(world, "body1", pose, grasp)
        assert valid.first_invalid(motion.dense(t["path"])) is None
        full = valid.counts["full"]
        assert valid.first_invalid(motion.dense(t["path"][::-1])) is None  # the way back: the same states
        assert valid.first_invalid(motion.dense(t["path"])) is None
        assert valid.counts["full"] == full
        plain = Validity(world, arm_columns(world))
        world.attach(None)
        for q in motion.dense(t["path"])[:5]:
            plain.check(q.tolist())
            plain.check(q.tolist())
        assert plain.counts["full"] == 5 and plain.counts["memo"] == 5
    finally:
        world.close()


def _crosses_box(path, box) -> bool:
    x, y, yaw, hx, hy = box
    for a, b in itertools.pairwise(path):
        for f in np.linspace(0, 1, 200):
            px, py = a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f
            u = (px - x) * math.cos(yaw) + (py - y) * math.sin(yaw)
            v = -(px - x) * math.sin(yaw) + (py - y) * math.cos(yaw)
            if abs(u) < hx and abs(v) < hy:
                return True
    return False


def test_a_path_around_a_grown_footprint_stays_out_of_it() -> None:
    reach = 0.3
    box = (0.0, 0.0, 0.4, 0.4, 0.2)
    roadmap = base_paths.Roadmap([(*box, reach)])
    start, goal = (-1.2, 0.1, 0.0), (1.2, -0.1, math.pi / 2)
    path = next(base_paths.around(roadmap, start, goal))
    assert path[0] == list(start) and path[-1] == list(goal)
    grown = (*box[:3], box[3] + reach, box[4] + reach)
    assert not _crosses_box(path, grown)
    assert _crosses_box([start, goal], grown)  # the straight line would go through it
    # the yaw turns from the start's to the goal's along the way, without wrapping
    yaws = [q[2] for q in path]
    assert yaws == sorted(yaws)


def test_a_start_inside_a_grown_footprint_slides_out_backwards_first() -> None:
    roadmap = base_paths.Roadmap([(0.0, 0.0, 0.0, 0.5, 0.5, 0.3)])
    start = (-0.9, 0.0, 0.0)  # facing the box from 0.4 m: inside the grown footprint
    path = next(base_paths.around(roadmap, start, (-2.0, 0.0, 0.0)))
    assert path[1][0] < start[0] and abs(path[1][1]) < 1e-9  # straight back along its heading
    assert path[1][2] == start[2]  # without turning while it is near the box


def test_a_base_motion_goes_around_the_counter_in_the_way() -> None:
    backend = PybulletBackend()
    scene = make_scene("cook", 2, 0)
    world = backend.build_world(scene_to_json(scene))
    try:
        state = make_model(scene).initial_state()
        table = next(s for s in scene.surfaces if s.name == "table_counter")
        behind = [table.pose[0] + table.size[0] / 2 + 0.45, table.pose[1], math.pi]  # beyond the table
        res = backend.evaluate(world, EvalRequest("plan-base-motion", ([0.0, 0.0, 0.0], behind), state, 3, 1))
        assert res.ok, res.reason
        path = res.outputs[0][0]["path"]
        assert len(path) > 2  # not the straight line through the counter

        def valid(q):
            world.set_conf(q)
            return world.collision() is None

        world.set_state(state)
        assert motion.first_invalid(path, valid) is None  # the full check, every 0.01 m / rad
    finally:
        world.close()


def test_base_motions_in_one_world_state_share_their_full_checks() -> None:
    world = PybulletBackend().build_world(scene_to_json(make_scene("cook", 2, 0)))
    try:
        state = make_model(world.scene).initial_state()
        world.set_state(state)
        arm = list(state["robot"][3:])
        start = [0.0, 0.0, 0.0, *arm]
        first = Validity(world, BASE_COLUMNS)
        assert first.check(start) is None and first.counts["full"] == 1
        again = Validity(world, BASE_COLUMNS)  # another motion from the same start, same world state
        assert again.check(start) is None
        assert again.counts["full"] == 0 and again.counts["memo"] == 1 and again.settled
        body = next(iter(state["bodies"]))
        moved = {**state, "bodies": {**state["bodies"], body: [0.3, 1.9, *state["bodies"][body][2:]]}}
        world.set_state(moved)  # a body elsewhere: another world state, checked afresh
        other = Validity(world, BASE_COLUMNS)
        assert other.check(start) is None and other.counts["full"] == 1
        world.set_state(state)
        world.attach(
            body,
            make_model(world.scene).discrete_choices(  # holding it: another state too
                "sample-grasp", [body, state["bodies"][body]], state
            )[0][0],
        )
        held = Validity(world, BASE_COLUMNS)
        held.check(start)
        assert held.counts["full"] == 1
    finally:
        world.close()
