"""The toy task ready to search: its world, its model and an in-process evaluator of its streams.

Shared by the search tests and ``etamp bench recording`` (the toy search it records).
"""

from __future__ import annotations

from services.planner.in_process import InProcessEvaluator

from .model import ToyModel
from .problem import make_world
from .streams import make_evaluate
from .world import ToyWorld


def toy(bodies: int, workers: int = 0) -> tuple[ToyWorld, ToyModel, InProcessEvaluator]:
    """``bodies`` bodies (seed 0); ``workers`` evaluator threads (0: evaluate in the caller's thread)."""
    world = make_world(bodies)
    return world, ToyModel(world), InProcessEvaluator(make_evaluate(world), workers=workers)
