"""The search's answer: the best plan so far, read off the success leaves, and the result it returns.

A success leaf's plan is the concrete steps recorded on the edges from the root down to it; a leaf
replaces the best plan only when it is cheaper (anytime search: ``best_over_time`` keeps each
improvement). The result's status is ``cancelled`` when the caller cancelled (the best plan kept),
otherwise ``succeeded`` with a plan, ``failed`` without one and with the reason :mod:`.outcome` gives.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from ..skeleton import Skeleton
from .config import SearchConfig
from .outcome import failure_reason
from .result import ConcretePlan, ConcreteStep, SearchResult, SearchStatus, SkeletonReport
from .source import SkeletonSource
from .tree import Node


class Incumbent:
    """The best plan found so far."""

    def __init__(self, elapsed: Callable[[], float]) -> None:
        self.elapsed = elapsed  # seconds since the search started
        self.plan: ConcretePlan | None = None
        self.reward: float | None = None
        self.over_time: list[tuple[float, float]] = []  # (seconds, cost) at each improvement

    def offer(self, leaf: Node) -> bool:
        """A success leaf was made: is its plan the new best? (Its skeleton is solved either way.)"""
        entry = leaf.entry
        assert entry is not None
        entry.report.solved = True
        if self.plan is not None and leaf.cost >= self.plan.cost:
            return False
        steps: list[ConcreteStep] = []
        node: Node | None = leaf
        while node is not None:
            steps[:0] = node.records
            node = node.parent
        self.plan = ConcretePlan(entry.index, tuple(steps), leaf.cost)
        self.reward = leaf.reward
        self.over_time.append((self.elapsed(), leaf.cost))
        return True


def build_result(
    why: str,
    reports: list[SkeletonReport],
    stats: dict[str, Any],
    *,
    best: Incumbent,
    searched: Sequence[Skeleton],
    dead: Sequence[str],
    failures: dict[tuple[str, str], int],
    source: SkeletonSource,
    config: SearchConfig,
    iterations: int,
    unavailable: str | None,
    unsolvable: str | None,
) -> SearchResult:
    """The result of a search that stopped for ``why`` (see Search._should_stop), with each skeleton's
    ``reports`` (see .outcome) and the search's ``stats``."""
    stats["stopped_by"] = why
    if unavailable:
        stats["unavailable"] = unavailable  # why the evaluator gave up (the job's warning says it)
    status: SearchStatus = (
        "cancelled" if why == "cancelled" else "succeeded" if best.plan is not None else "failed"
    )
    result = SearchResult(
        status=status,
        plan=best.plan,
        cost=best.plan.cost if best.plan else None,
        reward=best.reward,
        best_over_time=list(best.over_time),
        stats=stats,
        skeletons=reports,
        searched=list(searched),
    )
    if status == "cancelled":
        result.reason = "cancelled" + (" (the best plan so far is kept)" if best.plan else "")
    elif status == "failed":
        result.reason = failure_reason(
            why,
            reports,
            source=source,
            dead=dead,
            failures=failures,
            unavailable=unavailable,
            unsolvable=unsolvable,
            budget_s=config.budget_s,
            iterations=iterations,
            max_nodes=config.max_nodes,
        )
    return result
