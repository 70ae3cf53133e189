"""Re-checks of an earlier output in a new state (``EvalRequest.verify``).

The search reuses an output that the same stream produced for the same inputs in another state (a pick
and a later place sharing one IK trajectory, a motion reused after other bodies moved). Each stream says
whether that output still holds in the request's state: ``EvalResult(ok=True, outputs=[list(verify)])``,
or a failure with the reason and the movable bodies in the way (``blockers``).

- inverse-kinematics: the whole approach/retreat path, densely, in both modes (the body resting at its
  pose as an obstacle only the finger pads may touch at the grasp, and the body in the hand);
- plan-*-motion: the path, densely, with what the state holds (holding motions: the body in the hand);
- sample-pose / sample-place: the placement is free of the other bodies;
- test-visible: the visibility test again;
- sample-grasp(-direction): a grasp does not depend on the state: always ok.
"""

from __future__ import annotations

from typing import Any

import pybullet as p

from domains.pybullet import motion
from domains.pybullet.collision import PENETRATION_TOL
from domains.pybullet.streams.kinematics import both_modes
from domains.pybullet.streams.vision import test_visible
from domains.pybullet.validity import BASE_COLUMNS, Validity, arm_columns
from domains.pybullet.world import World
from services.planner.evaluation import EvalRequest, EvalResult


def _path(value: Any) -> list[list[float]]:
    if not isinstance(value, dict) or not isinstance(value.get("path"), list) or not value["path"]:
        raise ValueError(f"a trajectory is {{'path': [[...], ...]}}, got {value!r}"[:200])
    return value["path"]


def _dense_check(world: World, path: list[list[float]], valid: Validity, name: str) -> EvalResult | None:
    """None when every interpolated state is free, else the failure naming what is in the way."""
    k = motion.first_invalid(path, valid)
    if k is None:
        return None
    why, blocker = valid.last_hit, valid.last_blocker
    return EvalResult(
        False,
        reason=f"{name}: the reused path is blocked at state {k}: {why}",
        blockers=[blocker] if blocker else [],
    )


def _verify_ik(world: World, state: dict, inputs: list[Any], out: list[Any]) -> EvalResult | None:
    body, pose, grasp = inputs
    path = _path(out[1])
    world.set_state(state)
    return _dense_check(world, path, both_modes(world, body, pose, grasp), f"inverse-kinematics({body})")


def _verify_motion(
    world: World, state: dict, held: tuple[str, dict] | None, out: list[Any], name: str
) -> EvalResult | None:
    path = _path(out[0])
    world.set_state(state)
    world.attach(*held) if held else world.attach(None)
    moving = BASE_COLUMNS if "base" in name else arm_columns(world)
    return _dense_check(world, path, Validity(world, moving), name)


def _verify_pose(world: World, state: dict, inputs: list[Any], out: list[Any]) -> EvalResult | None:
    body = inputs[0]
    (pose,) = out
    world.set_state(state)
    if world.held == world.ids[body]:
        world.attach(None)  # the body is being placed
    world.set_body_pose(body, pose)
    uid = world.ids[body]
    p.performCollisionDetection(physicsClientId=world.cid)
    for c in p.getContactPoints(bodyA=uid, physicsClientId=world.cid):
        other = c[2] if c[1] == uid else c[1]
        if other == world.robot or other == world.held or c[8] >= -PENETRATION_TOL:
            continue
        name = world.checker.names.get(other, str(other))
        blockers = [name] if name in world.ids else []
        return EvalResult(
            False,
            reason=f"the placement of {body} at {list(pose[:3])} overlaps {name} now",
            blockers=blockers,
        )
    return None


def verify(world: World, request: EvalRequest) -> EvalResult:
    """Is ``request.verify`` (an output tuple) still valid in ``request.state``?"""
    out = list(request.verify or ())
    inputs = list(request.inputs)
    state = request.state
    stream = request.stream
    failure: EvalResult | None
    if stream == "inverse-kinematics":
        failure = _verify_ik(world, state, inputs, out)
    elif stream in ("plan-free-motion", "plan-base-motion"):
        failure = _verify_motion(world, state, None, out, stream)
    elif stream in ("plan-holding-motion", "plan-holding-base-motion"):
        failure = _verify_motion(world, state, (inputs[2], inputs[3]), out, stream)
    elif stream in ("sample-pose", "sample-place"):
        failure = _verify_pose(world, state, inputs, out)
    elif stream == "test-visible":
        res = test_visible(world, state, inputs, None, 1, request.seed)  # type: ignore[arg-type]
        failure = None if res.ok else res
    elif stream in ("sample-grasp", "sample-grasp-direction"):
        failure = None  # a grasp is a property of the body, not of the state
    else:
        return EvalResult(False, reason=f"{stream}: cannot verify outputs of this stream")
    return failure if failure is not None else EvalResult(True, outputs=[out])
