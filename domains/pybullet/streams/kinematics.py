"""inverse-kinematics: a grasp configuration and the approach/retreat path.

Fixed Panda (transport, regrasp): outputs ``(q, t)`` where ``q`` is the pre-grasp configuration (grasp
frame ``APPROACH`` metres back along the approach direction) and ``t = {"path": [q, q_grasp, q],
"grasp_index": 1}``. Mobile Panda (cook): outputs ``(bq, t)`` where ``bq = [x, y, yaw]`` is a base pose
from which the arm reaches, and ``t`` runs tuck -> pre-grasp -> grasp -> pre-grasp -> tuck with the base
parked (10-DOF waypoints). The path is collision-checked both with the body left at ``p`` (the pick's
approach, the place's retreat: an ordinary obstacle that only the finger pads may touch, and only at the
grasp) and with the body in the hand (the pick's retreat, the place's approach), so the same ``t`` serves
pick and place.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from domains.grasps import hand_pose
from domains.panda import HOME, TUCK
from domains.poses import compose
from domains.pybullet import motion
from domains.pybullet.ik import solve_ik
from domains.pybullet.validity import Validity, arm_columns
from domains.pybullet.world import World
from services.planner.evaluation import EvalResult

APPROACH = 0.1  # metres
APPROACH_STEPS = 4
BASE_TRIES = 12
# the grasp itself collides: the hand (or the held body) touches something at the grasp, which fixes the
# hand's pose, so no other arm posture or base pose helps
AT_THE_GRASP = " (at the grasp itself)"


def both_modes(world: World, body: str, pose: Sequence[float], grasp: dict) -> Validity:
    """Checks of arm configurations (the base parked) with the body resting at ``pose`` (an obstacle that
    only the finger pads may touch, at the grasp) and with the body in the hand."""

    def resting() -> None:
        world.set_target(body, pose, grasp)  # body left at its pose, nothing held

    def held() -> None:
        world.set_target(body, pose, grasp)
        world.attach(body, grasp)  # the body follows the hand

    return Validity(world, arm_columns(world), [resting, held], resting=pose)


def _at_the_grasp(valid: Validity, world: World) -> bool:
    """Whether the last configuration ``valid`` rejected collided through the hand assembly or the held
    body (at an IK solution for the grasp: what the grasp's pose alone decides)."""
    hit = valid.last_hit or ""
    return hit.startswith("held ") or (
        hit.startswith("robot link ") and valid.last_link in world.spec.hand_links
    )


def _ik_check(
    valid: Validity, world: World, body: str, base: list[float], blockers: set[str] | None
) -> Callable[[list[float]], str | None]:
    """The collision test of IK solutions: ``valid`` on ``[*base, *q]``, collecting the movable bodies in the
    way of every rejected solution into ``blockers``."""

    def check(q: list[float]) -> str | None:
        if blockers is not None:
            valid.on_hit = lambda: blockers.update(world.blockers(exclude=[body]))
        try:
            return valid.check([*base, *q])
        finally:
            valid.on_hit = None

    return check


def arm_ik(
    world: World,
    body: str,
    pose: Sequence[float],
    grasp: dict,
    rng,
    base: list[float],
    blockers: set[str] | None = None,
    valid: Validity | None = None,
) -> tuple[Any, str]:
    """Arm path pre-grasp -> grasp (list of joint vectors), or (None, why).
    ``base`` is [] for the fixed Panda.
    ``blockers`` collects the movable bodies that rejected IK solutions ran into; ``valid``: the checks
    of this base pose (:func:`both_modes`), shared with the caller's."""
    world.attach(body, grasp)
    world.set_body_pose(body, pose)
    target = hand_pose(pose, grasp)
    seed = list(TUCK if world.mobile else HOME)
    valid = valid if valid is not None else both_modes(world, body, pose, grasp)
    check = _ik_check(valid, world, body, base, blockers)
    hopeless: list[bool] = []

    def give_up() -> bool:
        hopeless.append(_at_the_grasp(valid, world))
        return hopeless[-1]

    qg, why = solve_ik(world, target[0], target[1], rng, seed, collision=check, hopeless=give_up)
    if qg is None:
        return None, f"grasp: {why}" + (AT_THE_GRASP if hopeless and hopeless[-1] else "")
    # the approach is a straight line of the grasp frame, solved backwards from the grasp in small steps
    path = [qg]
    for i in range(1, APPROACH_STEPS + 1):
        way = compose(target, ((0.0, 0.0, -APPROACH * i / APPROACH_STEPS), (0.0, 0.0, 0.0, 1.0)))
        q, why = solve_ik(world, way[0], way[1], rng, path[-1], restarts=0, collision=check)
        if q is None:
            return None, f"approach: {why}"
        path.append(q)
    path.reverse()
    if motion.first_invalid([[*base, *q] for q in path], valid) is not None:
        return None, "approach path in collision"
    return path, ""


def inverse_kinematics(
    world: World, state: dict, inputs: list[Any], rng: np.random.Generator, samples: int, seed: int
) -> EvalResult:
    body, pose, grasp = inputs
    world.set_state(state)
    if world.mobile:
        return _mobile_ik(world, state, body, pose, grasp, rng, seed)
    why = ""
    blockers: set[str] = set()
    for _ in range(3):
        sol, why = arm_ik(world, body, pose, grasp, rng, [], blockers)
        if why.endswith(AT_THE_GRASP):
            break
        if sol is not None:
            approach = [[round(v, 6) for v in q] for q in sol]
            qp = approach[0]
            t = {"path": approach + approach[-2::-1], "grasp_index": len(approach) - 1}
            return EvalResult(True, outputs=[[qp, t]], cost=motion.path_length(t["path"]))
    return EvalResult(False, reason=f"inverse-kinematics({body}): {why}", blockers=sorted(blockers))


def _mobile_ik(world: World, state: dict, body: str, pose, grasp: dict, rng, seed: int) -> EvalResult:
    why = "no base pose tried"
    blockers: set[str] = set()
    # the base stands 0.55-0.75 m from the body, facing it, on the side the body is seen from
    for attempt in range(BASE_TRIES):
        ang = rng.uniform(-math.pi, math.pi)
        d = rng.uniform(0.55, 0.75)
        bx, by = pose[0] - d * math.cos(ang), pose[1] - d * math.sin(ang)
        yaw = ang + rng.uniform(-0.3, 0.3)
        base = [float(bx), float(by), float((yaw + math.pi) % (2 * math.pi) - math.pi)]
        tuck = [*base, *TUCK]
        world.attach(None)
        world.set_body_pose(body, pose)
        world.set_conf(tuck)
        hit = world.collision()
        if hit is not None:
            why = f"base pose in collision: {hit}"
            blockers.update(world.blockers(exclude=[body]))
            continue
        world.set_base(*base)
        valid = both_modes(world, body, pose, grasp)
        sol, why = arm_ik(world, body, pose, grasp, rng, base, blockers, valid)
        if why.endswith(AT_THE_GRASP):
            break  # the same at every base pose
        if sol is None:
            continue
        approach = [[*base, *q] for q in sol]
        to_pre, why = motion.plan(
            tuck, approach[0], [*base, *world.lower], [*base, *world.upper], valid, seed + attempt, 1.0
        )
        if to_pre is None:
            why = f"arm to pre-grasp: {why}"
            continue
        there = [*to_pre, *approach[1:]]
        path = [[round(v, 6) for v in q] for q in [*there, *there[-2::-1]]]
        t = {"path": path, "grasp_index": len(there) - 1}
        bq = [round(v, 6) for v in base]
        return EvalResult(True, outputs=[[bq, t]], cost=motion.path_length(path, base=True))
    return EvalResult(False, reason=f"inverse-kinematics({body}): {why}", blockers=sorted(blockers))
