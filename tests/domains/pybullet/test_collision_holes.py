"""The planner's collision holes of issue 15, each shown closed with real pybullet worlds.

- only the finger pads may touch the held body: the palm inside it is a collision;
- the approach to a grasp treats the body as an ordinary obstacle: a grasp that drives the palm into the
  body has no IK solution (before, every hand link was excused while the body was "attached");
- every world has a floor: no collision-free configuration puts a link below it;
- the mobile Panda's platform collides with the counters (Bullet skips contacts between static objects).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from domains.grasps import hand_pose
from domains.panda import TUCK
from domains.pybullet.backend import PybulletBackend
from domains.pybullet.ik import solve_ik
from domains.pybullet.world import World
from domains.registry import make_model, make_scene
from domains.scene import scene_to_json
from services.planner.evaluation import EvalRequest

BACKEND = PybulletBackend()


def _deeper(g: dict, dz: float) -> dict:
    """A top grasp ``dz`` deeper into the body (grasp frame lower in the body frame)."""
    deep = copy.deepcopy(g)
    deep["tf"][2] -= dz
    deep["name"] = f"{g['name']}-deep"
    return deep


@pytest.fixture(scope="module")
def one() -> tuple[World, object]:
    scene = make_scene("transport", 1, 0)
    world = World(scene)
    yield world, make_model(scene)
    world.close()


def test_the_palm_inside_the_held_body_is_a_collision(one) -> None:
    world, model = one
    state = model.initial_state()
    pose = state["bodies"]["body1"]
    g = model.grasps("body1")[0]
    for grasp, free in ((g, True), (_deeper(g, 0.036), False)):  # 3.6 cm deeper: the palm 2.2 cm inside
        world.set_state(state)
        target = hand_pose(pose, grasp)
        q, why = solve_ik(
            world,
            target[0],
            target[1],
            np.random.default_rng(0),
            list(state["robot"]),
            collision=lambda _q: None,
        )
        assert q is not None, why
        world.attach("body1", grasp)
        world.set_conf(q)  # the body follows the hand
        hit = world.collision()
        assert (hit is None) == free, hit
        if not free:
            assert "robot link 8 collides with body1" in hit  # the palm, not excused


def test_a_grasp_that_drives_the_palm_into_the_body_has_no_ik(one) -> None:
    world, model = one
    state = model.initial_state()
    pose = state["bodies"]["body1"]
    g = model.grasps("body1")[0]
    assert BACKEND.evaluate(world, EvalRequest("inverse-kinematics", ("body1", pose, g), state, 1)).ok
    deep = BACKEND.evaluate(
        world, EvalRequest("inverse-kinematics", ("body1", pose, _deeper(g, 0.036)), state, 1)
    )
    assert not deep.ok and "collides with body1" in deep.reason, deep.reason


def test_no_collision_free_configuration_reaches_below_the_floor(one) -> None:
    """Measured with the validator's own link hulls (pybullet's AABBs carry a margin)."""
    from services.validator.replay import robot_model

    world, _ = one
    assert world.floor is not None
    robot = robot_model("panda")
    rng = np.random.default_rng(7)
    free, lowest = [], []
    for _ in range(400):
        q = list(rng.uniform(world.lower, world.upper))
        world.attach(None)
        world.set_conf(q)
        if world.collision() is None:
            free.append(q)
    frames = robot.forward(np.array(free), (0.0, 0.0, 0.0, 0.0))
    for part in robot.parts:
        if part.link != robot.root:
            t = frames[part.link]
            lowest.append(
                (np.einsum("nij,vj->nvi", t[:, :3, :3], part.vertices)[..., 2] + t[:, None, 2, 3]).min(1)
            )
    below = int((np.min(lowest, axis=0) < -0.002).sum())
    assert len(free) > 100 and below == 0, (len(free), below)


def test_custom_scenes_have_a_floor_unless_they_say_otherwise() -> None:
    scene = scene_to_json(make_scene("transport", 1, 0))
    scene.pop("floor")
    scene["family"] = "custom"
    world = BACKEND.build_world(scene)
    assert world.floor is not None and world.scene.floor.z == 0.0
    world.close()
    scene["floor"] = None
    world = BACKEND.build_world(scene)
    assert world.floor is None
    world.close()


def test_the_mobile_platform_collides_with_a_counter() -> None:
    scene = make_scene("cook", 1, 0)
    world = World(scene)
    counter = scene.surface("table_counter")
    world.set_conf(
        [counter.pose[0] - counter.size[0] / 2 - 0.1, counter.pose[1], 0.0, *TUCK]
    )  # platform 15 cm in
    hit = world.collision()
    assert hit is not None and "robot link -1 collides with table_counter" in hit, hit
    world.set_conf([0.0, 0.0, 0.0, *TUCK])  # the start: free
    assert world.collision() is None
    world.close()


def test_a_platform_corner_grazing_a_counter_deeper_than_the_validator_allows_is_a_collision() -> None:
    """Cook-3 seed 3: the platform's corner sinks 1.18 mm (exact, by the separating axes) into the
    counter's edge; Bullet reports 0.98 mm there, so the planner checks at half the validator's 1 mm."""
    scene = make_scene("cook", 3, 3)
    world = World(scene)
    world.set_conf([1.318025, -0.678228, -1.720676, *TUCK])
    hit = world.collision()
    assert hit is not None and "collides with table_counter" in hit, hit
    world.set_conf([1.3279, -0.6684, -1.7274, *TUCK])  # one dense step earlier: 8.9 mm clear
    assert world.collision() is None
    world.close()
