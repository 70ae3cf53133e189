"""Inverse kinematics for the Panda's grasp frame: pybullet's damped least squares with joint limits and
rest poses (100 iterations), a few seeded random restarts, and checks of the residual, the limits and
collisions (the caller sets what is held)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pybullet as p

from domains.panda import FINGER_OPEN
from domains.pybullet.world import World

POS_TOL = 1e-3  # metres
ANG_TOL = 0.01  # radians
REFINE = 3


def _angle(q1: Sequence[float], q2: Sequence[float]) -> float:
    d = abs(sum(a * b for a, b in zip(q1, q2, strict=True)))
    return 2 * math.acos(min(1.0, d))


def solve_ik(
    world: World,
    pos: Sequence[float],
    quat: Sequence[float],
    rng: np.random.Generator,
    seed_conf: Sequence[float],
    restarts: int = 4,
    collision: Callable[[list[float]], str | None] | None = None,
    hopeless: Callable[[], bool] | None = None,
) -> tuple[list[float] | None, str]:
    """Arm joints that put the grasp frame at (pos, quat), or (None, why).

    ``collision(q)`` (None when free, else a description) rejects solutions; restarts from random seeds
    then look for another arm posture, unless ``hopeless()`` says after a rejection that no posture can
    help. Default: the world's current held body and obstacles."""
    lower, upper = world.lower, world.upper
    ll = [*lower, 0.0, 0.0]
    ul = [*upper, FINGER_OPEN, FINGER_OPEN]
    jr = [u - lo for lo, u in zip(ll, ul, strict=True)]
    rest = [*seed_conf, FINGER_OPEN, FINGER_OPEN]
    why = "no IK solution"
    for attempt in range(restarts + 1):
        start = list(seed_conf) if attempt == 0 else list(rng.uniform(lower, upper))
        world.set_arm(start)
        # the null-space solve (limits, rest pose) picks the posture but leaves ~2 mm of residual;
        # a few plain solves from its answer then converge to ~1e-5 m
        sol = p.calculateInverseKinematics(
            world.robot,
            world.spec.grasp_link,
            list(pos),
            list(quat),
            lowerLimits=ll,
            upperLimits=ul,
            jointRanges=jr,
            restPoses=rest,
            maxNumIterations=100,
            residualThreshold=1e-4,
            physicsClientId=world.cid,
        )
        world.set_arm(sol[:7])
        for _ in range(REFINE):
            sol = p.calculateInverseKinematics(
                world.robot,
                world.spec.grasp_link,
                list(pos),
                list(quat),
                maxNumIterations=100,
                residualThreshold=1e-5,
                physicsClientId=world.cid,
            )
            world.set_arm(sol[:7])
            if math.dist(world.hand_pose()[0], pos) < 1e-4:
                break
        q = list(sol[:7])
        if any(v < lo - 1e-6 or v > u + 1e-6 for v, lo, u in zip(q, lower, upper, strict=True)):
            why = why if why.startswith("in collision") else "IK solution outside the joint limits"
            continue
        hp, hq = world.hand_pose()
        if math.dist(hp, pos) > POS_TOL or _angle(hq, quat) > ANG_TOL:
            why = why if why.startswith("in collision") else "IK did not converge (residual too large)"
            continue
        if collision is None:
            world.set_conf(world_conf(world, q))
            hit = world.collision()
        else:
            hit = collision(q)
        if hit:
            why = f"in collision: {hit}"
            if hopeless is not None and hopeless():
                break
            continue
        return q, ""
    return None, why


def world_conf(world: World, arm: Sequence[float]) -> list[float]:
    """Full configuration with the current base (mobile) and the given arm joints."""
    if not world.mobile:
        return list(arm)
    pos, q = p.getBasePositionAndOrientation(world.robot, physicsClientId=world.cid)
    yaw = math.atan2(2 * (q[3] * q[2] + q[0] * q[1]), 1 - 2 * (q[1] ** 2 + q[2] ** 2))
    return [pos[0], pos[1], yaw, *arm]
