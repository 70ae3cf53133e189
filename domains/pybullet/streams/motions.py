"""Motion streams: free and holding arm motions (fixed Panda), base motions with the arm tucked (cook).

Every state is checked through a :class:`~domains.pybullet.validity.Validity` (a memo, the broad phase,
Bullet's narrow phase where the boxes cannot tell). Base motions try, after the straight line and before
RRTConnect, the shortest paths around the obstacles' footprints grown by the robot's reach
(domains/pybullet/base_paths.py), then the back-off paths of :func:`base_candidates`: the base poses of a
plan stand near the counters facing them, and the straight line between two of them usually drives
through a counter's corner (99 of 131 on a cook-6 job).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from domains.pybullet import base_paths, motion
from domains.pybullet.validity import BASE_COLUMNS, Validity, WithTail, arm_columns
from domains.pybullet.world import World
from services.planner.evaluation import EvalResult

ARM_TIMEOUT_S = 2.0
BASE_MARGIN = 1.0  # metres of floor around the fixed objects that the base may use
BACK_OFF = (0.15, 0.3, 0.5)  # metres the base backs away along its heading, shortest first


def base_candidates(b1: Sequence[float], b2: Sequence[float]) -> list[list[list[float]]]:
    """Paths from base pose ``b1`` to ``b2`` to try after the straight line: turn on the spot then drive,
    drive then turn; then for each back-off distance, back away from ``b1``, drive (turning on the way, or
    turning first, or turning last) to the pose that distance behind ``b2``, and move in to it."""
    x1, y1, t1 = (float(v) for v in b1)
    x2, y2, t2 = (float(v) for v in b2)
    out = [[[x1, y1, t1], [x1, y1, t2], [x2, y2, t2]], [[x1, y1, t1], [x2, y2, t1], [x2, y2, t2]]]
    for d in BACK_OFF:
        s = [x1 - d * math.cos(t1), y1 - d * math.sin(t1), t1]
        g = [x2 - d * math.cos(t2), y2 - d * math.sin(t2), t2]
        start, goal = [x1, y1, t1], [x2, y2, t2]
        out.append([start, s, g, goal])
        out.append([start, s, [s[0], s[1], t2], g, goal])
        out.append([start, s, [g[0], g[1], t1], g, goal])
    return out


def _result(path: motion.Path | None, why: str, name: str, base: bool) -> EvalResult:
    if path is None:
        return EvalResult(False, reason=f"{name}: {why}")
    path = [[round(v, 6) for v in q] for q in path]
    return EvalResult(True, outputs=[[{"path": path}]], cost=motion.path_length(path, base=base))


def _candidates(validity: Validity, conf: list[float], bq1: list[float], bq2: list[float]):
    """The geometric paths to try before RRTConnect, made as they are asked for: around the grown
    footprints (their roadmap kept per world and set of footprints), then backing off."""
    footprints = validity.planar(conf).footprints()
    key = ("base-roadmap", tuple(footprints))
    roadmap = validity.world.chain().memo(key, lambda: base_paths.Roadmap(footprints))
    yield from base_paths.around(roadmap, bq1, bq2)
    yield from base_candidates(bq1, bq2)


def _arm(
    world: World, state: dict, q1, q2, held: tuple[str, dict] | None, seed: int, name: str
) -> EvalResult:
    world.set_state(state)
    world.attach(*held) if held else world.attach(None)
    valid = Validity(world, arm_columns(world))
    path, why = motion.plan(q1, q2, world.lower, world.upper, valid, seed, ARM_TIMEOUT_S)
    return _result(path, why, name, False)


def plan_free_motion(
    world: World, state: dict, inputs: list[Any], rng: np.random.Generator, samples: int, seed: int
) -> EvalResult:
    q1, q2 = inputs
    return _arm(world, state, q1, q2, None, seed, "plan-free-motion")


def plan_holding_motion(
    world: World, state: dict, inputs: list[Any], rng: np.random.Generator, samples: int, seed: int
) -> EvalResult:
    q1, q2, body, grasp = inputs
    return _arm(world, state, q1, q2, (body, grasp), seed, "plan-holding-motion")


def _floor_bounds(world: World) -> tuple[list[float], list[float]]:
    xs = [s.pose[0] + d * s.size[0] / 2 for s in world.scene.surfaces for d in (-1, 1)] + [
        world.scene.robot.base[0]
    ]
    ys = [s.pose[1] + d * s.size[1] / 2 for s in world.scene.surfaces for d in (-1, 1)] + [
        world.scene.robot.base[1]
    ]
    return [min(xs) - BASE_MARGIN, min(ys) - BASE_MARGIN, -np.pi], [
        max(xs) + BASE_MARGIN,
        max(ys) + BASE_MARGIN,
        np.pi,
    ]


def _base(
    world: World, state: dict, bq1, bq2, held: tuple[str, dict] | None, seed: int, name: str
) -> EvalResult:
    world.set_state(state)
    world.attach(*held) if held else world.attach(None)
    arm = list(state["robot"][3:])  # the arm stays as it is (tucked after every pick and place)
    lo, hi = _floor_bounds(world)
    validity = Validity(world, BASE_COLUMNS)
    valid = WithTail(validity, arm)
    candidates = _candidates(validity, [*bq1, *arm], list(bq1), list(bq2))
    path, why = motion.plan(list(bq1), list(bq2), lo, hi, valid, seed, ARM_TIMEOUT_S, candidates=candidates)
    if path is not None:
        path = [[*b, *arm] for b in path]
    return _result(path, why, name, True)


def plan_base_motion(
    world: World, state: dict, inputs: list[Any], rng: np.random.Generator, samples: int, seed: int
) -> EvalResult:
    bq1, bq2 = inputs
    return _base(world, state, bq1, bq2, None, seed, "plan-base-motion")


def plan_holding_base_motion(
    world: World, state: dict, inputs: list[Any], rng: np.random.Generator, samples: int, seed: int
) -> EvalResult:
    bq1, bq2, body, grasp = inputs
    return _base(world, state, bq1, bq2, (body, grasp), seed, "plan-holding-base-motion")
