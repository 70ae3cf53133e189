"""Stream name -> implementation (domains/CONTRACT.md names)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from domains.pybullet.streams.kinematics import inverse_kinematics
from domains.pybullet.streams.motions import (
    plan_base_motion,
    plan_free_motion,
    plan_holding_base_motion,
    plan_holding_motion,
)
from domains.pybullet.streams.placement import sample_grasp, sample_pose
from domains.pybullet.streams.vision import test_visible
from domains.pybullet.world import World
from services.planner.evaluation import EvalResult

StreamFn = Callable[[World, dict, list[Any], np.random.Generator, int, int], EvalResult]


def _decision(fn) -> StreamFn:
    def call(
        world: World, state: dict, inputs: list[Any], rng: np.random.Generator, samples: int, seed: int
    ) -> EvalResult:
        return fn(world, state, inputs, rng, samples)

    return call


STREAMS: dict[str, StreamFn] = {
    "sample-pose": _decision(sample_pose),
    "sample-place": _decision(sample_pose),
    "sample-grasp": _decision(sample_grasp),
    "sample-grasp-direction": _decision(sample_grasp),
    "inverse-kinematics": inverse_kinematics,
    "plan-free-motion": plan_free_motion,
    "plan-holding-motion": plan_holding_motion,
    "plan-base-motion": plan_base_motion,
    "plan-holding-base-motion": plan_holding_base_motion,
    "test-visible": test_visible,
}
