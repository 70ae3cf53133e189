"""Decision streams: stable collision-free placements, grasp choices."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pybullet as p

from domains.poses import footprint
from domains.pybullet.collision import PENETRATION_TOL
from domains.pybullet.world import World
from services.planner.evaluation import EvalResult

TRIES_PER_SAMPLE = 40


def _yaw(world: World, rng: np.random.Generator) -> float:
    if (
        world.scene.family == "regrasp"
    ):  # upright and square to the shelf opening, so a side grasp can face it
        return float(rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2]) + rng.uniform(-0.1, 0.1))
    return float(rng.uniform(-math.pi, math.pi))


def _never_fits(size, region_size) -> bool:
    """Whether the body's footprint fits the region at no yaw (checked every degree; bodies are boxes or
    upright cylinders, whose footprint ``footprint`` bounds)."""
    for deg in range(0, 180):
        hx, hy = footprint(size, math.radians(deg))
        if hx * 2 <= region_size[0] and hy * 2 <= region_size[1]:
            return False
    return True


def placement_free(world: World, body: str) -> str | None:
    """None if ``body`` (at its current pose) touches no other body or fixed object
    deeper than the tolerance."""
    uid = world.ids[body]
    p.performCollisionDetection(physicsClientId=world.cid)
    for c in p.getContactPoints(bodyA=uid, physicsClientId=world.cid):
        other = c[2] if c[1] == uid else c[1]
        if other == world.robot or other == world.held:
            continue
        if c[8] < -PENETRATION_TOL:
            return f"overlaps {world.checker.names.get(other, other)}"
    return None


def sample_pose(
    world: World, state: dict, inputs: list[Any], rng: np.random.Generator, samples: int
) -> EvalResult:
    body, region = inputs[0], inputs[1]
    scene = world.scene
    try:
        b = scene.body(body)
        r = scene.region(region)
    except KeyError as exc:
        return EvalResult(False, reason=str(exc))
    world.set_state(state)
    if world.held == world.ids[body]:
        world.attach(None)  # the body is being placed: it no longer follows the hand here
    if _never_fits(b.size, r.size):  # no state can change that: the stream instance is dead
        return EvalResult(False, reason=f"{body} does not fit in {region} at any yaw", certain=True)
    z = scene.region_top(region) + b.size[2] / 2
    out: list[list[Any]] = []
    for _ in range(max(1, samples) * TRIES_PER_SAMPLE):
        yaw = _yaw(world, rng)
        hx, hy = footprint(b.size, yaw)
        mx, my = r.size[0] / 2 - hx, r.size[1] / 2 - hy
        if mx < 0 or my < 0:
            continue
        pose = [float(r.center[0] + rng.uniform(-mx, mx)), float(r.center[1] + rng.uniform(-my, my)), z, yaw]
        world.set_body_pose(body, pose)
        if placement_free(world, body) is None:
            out.append([[round(v, 6) for v in pose]])
            if len(out) >= samples:
                break
    if not out:
        return EvalResult(False, reason=f"no collision-free placement of {body} in {region}")
    return EvalResult(True, outputs=out)


def sample_grasp(
    world: World, state: dict, inputs: list[Any], rng: np.random.Generator, samples: int
) -> EvalResult:
    model = world.model()
    stream = "sample-grasp-direction" if world.scene.family == "regrasp" else "sample-grasp"
    choices = list(model.discrete_choices(stream, inputs, state))
    order = rng.permutation(len(choices))
    return EvalResult(True, outputs=[list(choices[i]) for i in order[: max(1, samples)]])
