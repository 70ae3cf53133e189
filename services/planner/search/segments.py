"""A skeleton as the binding tree's levels (Table II): ``[T0, D1, T1, D2, T2, ..., Dn, Tn]``.

Each ``D`` is one decision stream (``DomainModel.decision_kind`` is not None); each ``T`` groups the
other streams and the actions up to the next decision (possibly none). Before splitting, every stream
step is moved to just before its first consumer (keeping the order of actions): streams are evaluated
in the state of their tree node, so a stream the skeleton lists early (e.g. the grasp IK of a body that
must first be uncovered) must see the state the action that uses it will run in. Each placeholder is
still produced before its first use, so the skeleton stays valid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

from ..skeleton import ActionStep, Skeleton, Step, StreamStep, is_optimistic


@dataclass(frozen=True)
class Segment:
    kind: str  # "decision" | "transition"
    steps: tuple[Step, ...]

    @cached_property
    def streams(self) -> tuple[StreamStep, ...]:
        return tuple(s for s in self.steps if isinstance(s, StreamStep))


def _inputs(step: Step) -> tuple[str, ...]:
    return step.inputs if isinstance(step, StreamStep) else step.args


def sink_streams(steps: tuple[Step, ...]) -> tuple[Step, ...]:
    """Order steps so that each producing stream comes right before its first consumer.

    Actions and streams without outputs (tests) are anchors, kept in their order; a producer is emitted
    just before the first anchor (or producer) that needs one of its outputs. Producers nobody consumes
    keep their relative order at the end.
    """
    producer: dict[str, int] = {}
    for i, s in enumerate(steps):
        if isinstance(s, StreamStep):
            for o in s.outputs:
                producer.setdefault(o, i)
    emitted: set[int] = set()
    order: list[Step] = []

    def emit(i: int, stack: frozenset[int]) -> None:
        if i in emitted or i in stack:
            return
        for name in _inputs(steps[i]):
            j = producer.get(name)
            if j is not None and is_optimistic(name) and j != i:
                emit(j, stack | {i})
        emitted.add(i)
        order.append(steps[i])

    for i, s in enumerate(steps):
        if isinstance(s, ActionStep) or not s.outputs:
            emit(i, frozenset())
    for i in range(len(steps)):
        emit(i, frozenset())
    return tuple(order)


def split(skeleton: Skeleton, is_decision: Callable[[str], bool]) -> tuple[Segment, ...]:
    """The alternating segments of ``skeleton``; always starts and ends with a (maybe empty) transition."""
    segments: list[Segment] = []
    current: list[Step] = []
    for step in sink_streams(skeleton.steps):
        if isinstance(step, StreamStep) and is_decision(step.stream):
            segments.append(Segment("transition", tuple(current)))
            segments.append(Segment("decision", (step,)))
            current = []
        else:
            current.append(step)
    segments.append(Segment("transition", tuple(current)))
    return tuple(segments)


def unbound_placeholder(segments: tuple[Segment, ...]) -> str | None:
    """A message naming the first placeholder used before any stream produces it, else None."""
    produced: set[str] = set()
    for segment in segments:
        for step in segment.steps:
            for name in _inputs(step):
                if is_optimistic(name) and name not in produced:
                    return f"malformed skeleton: {name} is used by {step} before any stream produces it"
            if isinstance(step, StreamStep):
                produced.update(step.outputs)
    return None
