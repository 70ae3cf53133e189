"""Shared set-up for the search tests: a toy world, its model, an evaluator, and a tree walker."""

from __future__ import annotations

from collections.abc import Iterator

from domains.toy.model import ToyModel
from domains.toy.problem import make_world
from domains.toy.streams import make_evaluate
from domains.toy.world import ToyWorld
from services.planner.in_process import InProcessEvaluator
from services.planner.search.tree import Node


def toy(bodies: int, workers: int = 0) -> tuple[ToyWorld, ToyModel, InProcessEvaluator]:
    world = make_world(bodies)
    return world, ToyModel(world), InProcessEvaluator(make_evaluate(world), workers=workers)


def walk(node: Node) -> Iterator[Node]:
    yield node
    for child in node.children:
        yield from walk(child)
