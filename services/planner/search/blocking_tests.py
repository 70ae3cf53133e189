"""Blockers named by failing tests: what stays in the way whatever the search samples.

A stream implementation may say what was in the way (``Failure(blockers=[...])``); a PDDLStream domain's
collision test never does: ``(t-cfree ?b1 ?p1 ?b2 ?p2)`` is just false. When a test fails before an action
for ``EVIDENCE`` different concrete inputs (other samples of the skeleton's own choices), and the original
objects among its inputs that the action does not itself take (block ``b`` at its initial pose ``p1``)
are the same every time, those objects are in the action's way as surely as a named blocker: the search
turns them into a failure hint (:mod:`services.planner.skeletons.hints`), so skeletons that move them first
are planned and preferred. One failure is about its sample (another placement may be free).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..skeleton import ActionStep, Step, StreamStep, is_optimistic
from .cache import canonical

EVIDENCE = 2  # distinct failing inputs before a test's unmoved objects count as blockers


def action_after(steps: Sequence[Step], step: StreamStep) -> ActionStep | None:
    """The action a test is scheduled for: the first action after it."""
    if step not in steps:
        return None
    for s in steps[list(steps).index(step) + 1 :]:
        if isinstance(s, ActionStep):
            return s
    return None


class FailingTests:
    """Distinct failing inputs per (blocked action, the test's unmoved objects)."""

    def __init__(self) -> None:
        self._seen: dict[tuple[Any, ...], set[str]] = {}

    @staticmethod
    def unmoved(step: StreamStep, action: ActionStep) -> tuple[str, ...]:
        """The original objects among the test's inputs that are no argument of the action."""
        return tuple(x for x in step.inputs if not is_optimistic(x) and x not in action.args)

    def add(self, key: tuple[Any, ...], inputs: tuple[Any, ...]) -> bool:
        """Count one failure; True when it is the one that makes the evidence enough."""
        seen = self._seen.setdefault(key, set())
        before = len(seen)
        seen.add(canonical(inputs))
        return before < EVIDENCE <= len(seen)
