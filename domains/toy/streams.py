"""The toy family's stream implementations: what a worker would run, in pure Python.

``make_evaluate(world)`` returns the function an evaluator calls for each :class:`EvalRequest`. Every
stream is seeded by the request alone (same request, same answer, wherever it runs) and fails for a
geometric reason a person can read. Failure reasons carry no numbers so that the search's explanation can
count them.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence
from typing import Any

from services.planner.evaluation import EvalRequest, EvalResult

from .world import (
    GRASPS,
    REST_HEIGHT,
    ToyWorld,
    clearance_needed,
    grasp_approach,
    overlapping,
    path_length,
    reach_blockers,
    reach_failure,
)

MAX_VIA = 0.6  # the motion "planner" samples via heights in [REST_HEIGHT, MAX_VIA]
MOTION_TRIES = 3  # ... this many times before giving up (a sampling planner's timeout, in miniature)
APPROACH = 0.1  # vertical approach/retreat length of a grasp


def _sample_pose(
    world: ToyWorld, inputs: Sequence[Any], state: Any, rng: random.Random, samples: int
) -> EvalResult:
    body, region = inputs
    b, r = world.body(body), world.region(region)
    lo, hi = r.lo + b.width / 2, r.hi - b.width / 2
    if lo > hi:  # no state changes that: the stream instance is dead
        return EvalResult(ok=False, reason=f"{body} is wider than {region}", certain=True)
    return EvalResult(ok=True, outputs=[[round(rng.uniform(lo, hi), 4)] for _ in range(max(1, samples))])


def _sample_grasp(
    world: ToyWorld, inputs: Sequence[Any], state: Any, rng: random.Random, samples: int
) -> EvalResult:
    return EvalResult(ok=True, outputs=[[g] for g in GRASPS])


def _inverse_kinematics(
    world: ToyWorld, inputs: Sequence[Any], state: Any, rng: random.Random, samples: int
) -> EvalResult:
    body, x, grasp = inputs
    x = float(x)
    blocked = reach_failure(world, state, body, x, grasp)
    if blocked:
        blockers = (
            reach_blockers(world, state, body, grasp_approach(world, body, x, grasp))
            if grasp in GRASPS
            else []
        )
        return EvalResult(ok=False, reason=blocked, blockers=blockers)
    other = overlapping(world, state, body, x)
    if other:
        return EvalResult(ok=False, reason=f"{body} would overlap {other}")
    z = world.body(body).height + 0.02
    approach = {"kind": "approach", "path": [[x, z + APPROACH], [x, z], [x, z + APPROACH]]}
    return EvalResult(ok=True, outputs=[[x, approach]], cost=2 * APPROACH)


def _motion(
    world: ToyWorld, q1: float, q2: float, state: Any, held: str | None, rng: random.Random
) -> EvalResult:
    need = clearance_needed(world, state, q1, q2, held)
    for _ in range(MOTION_TRIES):
        via = round(rng.uniform(REST_HEIGHT, MAX_VIA), 4)
        if via >= need:
            path = [[q1, REST_HEIGHT], [q1, via], [q2, via], [q2, REST_HEIGHT]]
            kind = "holding" if held else "free"
            return EvalResult(ok=True, outputs=[[{"kind": kind, "path": path}]], cost=path_length(path))
    what = f"holding {held}" if held else "free"
    return EvalResult(ok=False, reason=f"no {what} motion found over the bodies in between")


def _plan_free_motion(
    world: ToyWorld, inputs: Sequence[Any], state: Any, rng: random.Random, samples: int
) -> EvalResult:
    q1, q2 = inputs
    return _motion(world, float(q1), float(q2), state, None, rng)


def _plan_holding_motion(
    world: ToyWorld, inputs: Sequence[Any], state: Any, rng: random.Random, samples: int
) -> EvalResult:
    q1, q2, body, _grasp = inputs
    return _motion(world, float(q1), float(q2), state, body, rng)


STREAMS: dict[str, Callable[..., EvalResult]] = {
    "sample-pose": _sample_pose,
    "sample-grasp": _sample_grasp,
    "inverse-kinematics": _inverse_kinematics,
    "plan-free-motion": _plan_free_motion,
    "plan-holding-motion": _plan_holding_motion,
}


def _verify(world: ToyWorld, request: EvalRequest) -> EvalResult:
    """Are the outputs of an earlier evaluation still valid in ``request.state``?"""
    outputs = list(request.verify or ())
    if request.stream == "inverse-kinematics":
        body, x, grasp = request.inputs
        blocked = reach_failure(world, request.state, body, float(x), grasp)
        if blocked:
            return EvalResult(
                ok=False,
                reason=blocked,
                blockers=reach_blockers(
                    world, request.state, body, grasp_approach(world, body, float(x), grasp)
                ),
            )
        other = overlapping(world, request.state, body, float(x))
        if other:
            return EvalResult(ok=False, reason=f"{body} would overlap {other}", blockers=[other])
    elif request.stream in ("plan-free-motion", "plan-holding-motion"):
        q1, q2 = float(request.inputs[0]), float(request.inputs[1])
        held = request.inputs[2] if request.stream == "plan-holding-motion" else None
        via = outputs[0]["path"][1][1]
        if via < clearance_needed(world, request.state, q1, q2, held):
            return EvalResult(ok=False, reason="the motion now passes through a body that moved in between")
    return EvalResult(ok=True, outputs=[outputs])


def make_evaluate(world: ToyWorld) -> Callable[[EvalRequest], EvalResult]:
    """The evaluation function for ``world`` (hand it to ``InProcessEvaluator``)."""

    def evaluate(request: EvalRequest) -> EvalResult:
        fn = STREAMS.get(request.stream)
        if fn is None:
            return EvalResult(
                ok=False, reason=f"unknown stream {request.stream!r}; toy streams: {sorted(STREAMS)}"
            )
        if request.verify is not None:
            return _verify(world, request)
        return fn(world, request.inputs, request.state, random.Random(request.seed), request.samples)

    return evaluate
