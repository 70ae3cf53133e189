"""test-visible: a ray test from the fixed camera to the body's top centre and centre.

Visibility certifies the pose against the fixed world and the other bodies; the robot is moved out of
the way for the test (it only occludes transiently and the PDDL fact does not depend on it)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pybullet as p

from domains.pybullet.world import World
from services.planner.evaluation import EvalResult


def visible(world: World, body: str, pose) -> bool:
    cam = world.scene.camera
    if cam is None:
        return False
    b = world.scene.body(body)
    world.set_body_pose(body, pose)
    uid = world.ids[body]
    targets = [[pose[0], pose[1], pose[2] + b.size[2] / 2 - 1e-3], [pose[0], pose[1], pose[2]]]
    moved = [world.robot] + ([world.held] if world.held is not None and world.held != uid else [])
    saved = [p.getBasePositionAndOrientation(m, physicsClientId=world.cid) for m in moved]
    for k, m in enumerate(moved):
        p.resetBasePositionAndOrientation(m, [0, 0, -100 - k], [0, 0, 0, 1], physicsClientId=world.cid)
    hits = p.rayTestBatch([list(cam.position)] * 2, targets, physicsClientId=world.cid)
    for m, (pos, q) in zip(moved, saved, strict=True):
        p.resetBasePositionAndOrientation(m, pos, q, physicsClientId=world.cid)
    return any(h[0] == uid for h in hits)


def test_visible(
    world: World, state: dict, inputs: list[Any], rng: np.random.Generator, samples: int, seed: int
) -> EvalResult:
    body, pose, camera = inputs
    world.set_state(state)
    if world.held == world.ids.get(body):
        world.attach(None)
    if visible(world, body, pose):
        return EvalResult(True, outputs=[[]])
    return EvalResult(False, reason=f"{body} at {pose[:3]} is not visible from {camera}")
