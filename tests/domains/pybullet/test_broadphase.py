"""The cheap checks in front of the full pybullet check are conservative: nothing that collides passes them.

- the numpy kinematics are pybullet's, and every link's collision shape lies inside its boxes (probes);
- two boxes the separating axis test calls apart do not touch (an independent engine, FCL, says so);
- a distance table's bound is never above Bullet's distance;
- the central property: states that a :class:`Validity` clears without the full check (the boxes, or
  Bullet on the pairs in doubt) pass the full check, for random configurations, for configurations near
  real paths, with nothing held, a body in the hand, and a body under the fingers, arm and base alike;
- a state that moves what the object holds still (the parked base) is checked in full.
"""

from __future__ import annotations

import json
import math

import fcl
import numpy as np
import pybullet as p
import pytest

from domains.panda import TUCK
from domains.pybullet import motion
from domains.pybullet.broadphase import MARGIN, separated
from domains.pybullet.chain import rotation, transform
from domains.pybullet.selfpairs import table_for
from domains.pybullet.validity import BASE_COLUMNS, Validity, arm_columns
from domains.pybullet.world import World
from domains.registry import make_model, make_scene
from domains.scene import parse_scene
from tests.domains.pybullet.broadphase_support import assert_cleared_states_pass
from tests.validator.mutation_support import FIXTURES


@pytest.fixture(scope="module", params=[("transport", 3, 1), ("cook", 3, 2)], ids=["fixed", "mobile"])
def world(request):
    w = World(make_scene(*request.param))
    yield w
    w.close()


def _confs(world: World, rng: np.random.Generator, n: int) -> np.ndarray:
    base = [[*rng.uniform(-1.5, 1.5, 2), rng.uniform(-math.pi, math.pi)] for _ in range(n)]
    arm = rng.uniform(world.lower, world.upper, (n, 7))
    return np.hstack([np.array(base), arm]) if world.mobile else arm


def test_the_chain_is_pybullets_kinematics(world: World) -> None:
    chain = world.chain()
    confs = _confs(world, np.random.default_rng(0), 40)
    frames = chain.frames(confs)
    worst = 0.0
    for q, f in zip(confs, frames, strict=True):
        world.set_conf(q.tolist())
        for k, link in enumerate(chain.links):
            if link.index < 0:
                pos, quat = p.getBasePositionAndOrientation(world.robot, physicsClientId=world.cid)
            else:
                s = p.getLinkState(
                    world.robot, link.index, computeForwardKinematics=True, physicsClientId=world.cid
                )
                pos, quat = s[4], s[5]
            worst = max(worst, float(np.abs(transform(pos, quat) - f[k]).max()))
    assert worst < 1e-5, worst


def test_no_probe_touches_a_link_outside_its_boxes(world: World) -> None:
    chain = world.chain()
    rng = np.random.default_rng(1)
    radius = 0.004
    shape = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=world.cid)
    probe = p.createMultiBody(0, shape, -1, [10, 10, 10], physicsClientId=world.cid)
    touched = 0
    try:
        for q in _confs(world, rng, 12):
            world.set_conf(q.tolist())
            frames = chain.frames(q[None])[0]
            for k in chain.geometric:
                link = chain.links[k].index
                lo, hi = (np.asarray(v) for v in p.getAABB(world.robot, link, physicsClientId=world.cid))
                pieces = [pc for pc in chain.pieces if pc.link == k]
                for point in rng.uniform(lo - 0.02, hi + 0.02, (60, 3)):
                    p.resetBasePositionAndOrientation(
                        probe, point.tolist(), [0, 0, 0, 1], physicsClientId=world.cid
                    )
                    hit = p.getClosestPoints(probe, world.robot, 0.0, -1, link, physicsClientId=world.cid)
                    if not hit:
                        continue
                    touched += 1
                    local = np.linalg.inv(frames[k]) @ np.append(point, 1.0)
                    inside = any(np.all(np.abs(local[:3] - pc.centre) <= pc.half + radius) for pc in pieces)
                    assert inside, f"link {link}: a probe at {point} touches it outside its boxes"
    finally:
        p.removeBody(probe, physicsClientId=world.cid)
    assert touched > 50  # the probes did reach the links


def test_boxes_the_test_calls_apart_do_not_touch() -> None:
    rng = np.random.default_rng(2)
    n = 3000
    ca, cb = rng.uniform(-0.3, 0.3, (n, 3)), rng.uniform(-0.3, 0.3, (n, 3))
    ha, hb = rng.uniform(0.01, 0.2, (n, 3)), rng.uniform(0.01, 0.2, (n, 3))
    ra = np.array([rotation(p.getQuaternionFromEuler(rng.uniform(-3, 3, 3).tolist())) for _ in range(n)])
    rb = np.array([rotation(p.getQuaternionFromEuler(rng.uniform(-3, 3, 3).tolist())) for _ in range(n)])
    apart = separated(ca, ra, ha, cb, rb, hb)
    request, result = fcl.CollisionRequest(), fcl.CollisionResult()
    for k in np.nonzero(apart)[0]:
        a = fcl.CollisionObject(fcl.Box(*(2 * ha[k])), fcl.Transform(ra[k], ca[k]))
        b = fcl.CollisionObject(fcl.Box(*(2 * hb[k])), fcl.Transform(rb[k], cb[k]))
        result = fcl.CollisionResult()
        assert fcl.collide(a, b, request, result) == 0, f"boxes {k} called apart collide"
    assert 0.2 < apart.mean() < 0.9  # both verdicts occur
    assert not separated(ca, ra, ha, ca, rb, hb).any()  # boxes sharing a centre always overlap


def test_a_distance_table_never_bounds_above_bullets_distance(world: World) -> None:
    chain = world.chain()
    offset = 1 if world.mobile else 0
    forearm, wrist, hand = 4 + offset, 6 + offset, 8 + offset  # panda_link5, panda_link7, panda_hand
    moving = frozenset(arm_columns(world))
    rng = np.random.default_rng(3)
    confs = _confs(world, rng, 300)
    for a, b in ((forearm, wrist), (forearm, hand)):
        table = table_for(world, chain, a, b, moving)
        assert table is not None
        bound = table.clearance(confs)
        for q, lower in zip(confs, bound, strict=True):
            world.set_conf(q.tolist())
            pts = p.getClosestPoints(world.robot, world.robot, 0.5, a, b, physicsClientId=world.cid)
            assert lower <= min(c[8] for c in pts) + 1e-9


def test_what_the_cheap_checks_clear_the_full_check_passes_random_arms(world: World) -> None:
    rng = np.random.default_rng(4)
    state = make_model(world.scene).initial_state()
    world.set_state(state)
    start = world.initial_conf()
    body = sorted(state["bodies"])[0]
    pose = state["bodies"][body]
    grasp = next(c[0] for c in make_model(world.scene).discrete_choices("sample-grasp", [body, pose], state))
    confs = _confs(world, rng, 400)
    if world.mobile:
        confs[:, :3] = start[:3]  # the base parked, the arm anywhere
    cleared = 0
    for held in (None, (body, grasp)):
        world.set_state(state)
        world.attach(*held) if held else world.attach(None)
        cleared += assert_cleared_states_pass(world, Validity(world, arm_columns(world)), start, confs)
    assert cleared > 100  # the cheap checks did clear states


def test_what_the_cheap_checks_clear_the_full_check_passes_near_real_paths() -> None:
    """States within a few centimetres of real plans' paths: where cheap checks are most tempted."""
    rng = np.random.default_rng(5)
    cleared = 0
    for name in ("transport3.json", "cook1.json", "regrasp.json"):
        plan = json.loads((FIXTURES / name).read_text())
        world = World(parse_scene(plan["scene"]))
        try:
            for action in plan["actions"]:
                if not action.get("trajectory"):
                    continue
                states = motion.dense(action["trajectory"])[::3]
                base = world.mobile and action["name"].startswith("move_base")
                moving = BASE_COLUMNS if base else arm_columns(world)
                noisy = states.copy()
                noisy[:, moving] += rng.normal(0, 0.03, (len(states), len(moving)))
                for held in (None, "held"):
                    world.set_state(
                        {
                            "bodies": {b.name: list(b.pose) for b in world.scene.bodies},
                            "robot": states[0].tolist(),
                            "held": None,
                        }
                    )
                    if held:
                        body = world.scene.bodies[0].name
                        world.attach(body, {"tf": [0, 0, 0.01, 0.707106781, 0.707106781, 0, 0]})
                    valid = Validity(world, moving)
                    start = states[0].tolist()
                    if valid.check(start) is not None:
                        continue  # a held body made up for the test may collide at the start: nothing settles
                    cleared += assert_cleared_states_pass(world, valid, start, noisy)
        finally:
            world.close()
    assert cleared > 500


def test_what_the_cheap_checks_clear_the_full_check_passes_random_bases() -> None:
    world = World(make_scene("cook", 4, 3))
    try:
        rng = np.random.default_rng(6)
        model = make_model(world.scene)
        state = model.initial_state()
        body = "body1"
        grasp = next(
            c[0] for c in model.discrete_choices("sample-grasp", [body, state["bodies"][body]], state)
        )
        bases = np.array(
            [[*rng.uniform(-1.6, 1.6, 2), rng.uniform(-math.pi, math.pi), *TUCK] for _ in range(3000)]
        )
        cleared = 0
        for held in (None, (body, grasp)):
            world.set_state(state)
            world.attach(*held) if held else world.attach(None)
            cleared += assert_cleared_states_pass(
                world, Validity(world, BASE_COLUMNS), [0, 0, 0, *TUCK], bases
            )
        assert cleared > 2000
    finally:
        world.close()


def test_a_state_that_moves_what_should_stay_is_checked_in_full() -> None:
    world = World(make_scene("cook", 2, 0))
    try:
        valid = Validity(world, arm_columns(world))  # the base parked at the first state's pose
        start = world.initial_conf()
        assert valid.check(start) is None
        moved = np.array([[start[0] + 0.5, *start[1:]]])
        assert not valid.cleared(moved).any()
    finally:
        world.close()


def test_margin_is_positive() -> None:
    assert MARGIN > 0
