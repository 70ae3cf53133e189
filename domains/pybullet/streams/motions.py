"""Motion streams: free and holding arm motions (fixed Panda), base motions with the arm tucked (cook)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from domains.pybullet import motion
from domains.pybullet.world import World
from services.planner.evaluation import EvalResult

ARM_TIMEOUT_S = 2.0
BASE_MARGIN = 1.0  # metres of floor around the fixed objects that the base may use


def _valid(world: World) -> motion.Valid:
    def valid(conf: Sequence[float]) -> bool:
        world.set_conf(conf)
        return world.collision() is None

    return valid


def _result(path: motion.Path | None, why: str, name: str, base: bool) -> EvalResult:
    if path is None:
        return EvalResult(False, reason=f"{name}: {why}")
    path = [[round(v, 6) for v in q] for q in path]
    return EvalResult(True, outputs=[[{"path": path}]], cost=motion.path_length(path, base=base))


def _arm(
    world: World, state: dict, q1, q2, held: tuple[str, dict] | None, seed: int, name: str
) -> EvalResult:
    world.set_state(state)
    world.attach(*held) if held else world.attach(None)
    path, why = motion.plan(q1, q2, world.lower, world.upper, _valid(world), seed, ARM_TIMEOUT_S)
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
    base_valid = _valid(world)

    def valid(b: Sequence[float]) -> bool:
        return base_valid([*b, *arm])

    path, why = motion.plan(list(bq1), list(bq2), lo, hi, valid, seed, ARM_TIMEOUT_S)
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
