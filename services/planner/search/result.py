"""What a search returns: the concrete plan, its cost over time, the skeletons it searched, statistics and,
on failure, why."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from ..skeleton import Skeleton

SearchStatus = Literal["succeeded", "failed", "cancelled"]


@dataclass(frozen=True)
class ConcreteStep:
    """One skeleton step with its concrete values.

    Actions: ``values`` = the concrete value of every argument (PDDL parameter order), ``symbols`` = the
    skeleton's names, ``cost`` = the action's total-cost on them (a domain package's; 0 for the families).
    Streams: ``values`` = concrete inputs, ``outputs`` = concrete outputs, ``cost`` = motion cost the
    evaluation added.
    """

    type: Literal["stream", "action"]
    name: str
    symbols: tuple[str, ...]
    values: tuple[Any, ...]
    outputs: tuple[Any, ...] = ()
    output_symbols: tuple[str, ...] = ()
    cost: float = 0.0

    def to_json(self) -> dict[str, Any]:
        if self.type == "action":
            return {
                "type": "action",
                "name": self.name,
                "args": list(self.values),
                "symbols": list(self.symbols),
            }
        return {
            "type": "stream",
            "name": self.name,
            "inputs": list(self.values),
            "input_symbols": list(self.symbols),
            "outputs": list(self.outputs),
            "output_symbols": list(self.output_symbols),
            "cost": self.cost,
        }


@dataclass(frozen=True)
class ConcretePlan:
    """A skeleton (by index) with every step bound. Steps are in evaluation order: the skeleton's actions
    in their order, each stream right before its first consumer (see :mod:`.segments`)."""

    skeleton_index: int
    steps: tuple[ConcreteStep, ...]
    cost: float  # the streams' motion costs plus the actions' costs (see ConcreteStep.cost)

    @property
    def actions(self) -> list[tuple[str, tuple[Any, ...]]]:
        return [(s.name, s.values) for s in self.steps if s.type == "action"]

    def to_json(self) -> dict[str, Any]:
        return {
            "skeleton_index": self.skeleton_index,
            "cost": self.cost,
            "steps": [s.to_json() for s in self.steps],
        }


@dataclass
class SkeletonReport:
    """How one skeleton fared: what a person reads when no plan was found."""

    index: int
    cost: float
    decisions: int  # depth_i: decision nodes in the skeleton
    visits: int = 0
    deepest: int = 0  # most decisions bound on any branch
    solved: bool = False
    failures: int = 0
    top_stream: str | None = None  # the stream (or action) that failed most
    top_reason: str | None = None  # its most common reason

    def to_json(self) -> dict[str, Any]:
        return dict(vars(self))


@dataclass
class SearchResult:
    status: SearchStatus
    plan: ConcretePlan | None = None
    cost: float | None = None
    reward: float | None = None
    best_over_time: list[tuple[float, float]] = field(default_factory=list)  # (elapsed_s, cost)
    stats: dict[str, Any] = field(default_factory=dict)
    skeletons: list[SkeletonReport] = field(default_factory=list)
    reason: str | None = None  # one line for a person when status != succeeded
    # the skeletons the root admitted, in order: ``plan.skeleton_index`` and ``SkeletonReport.index`` index it
    searched: list[Skeleton] = field(default_factory=list)
    # what the skeleton stage did, when :func:`services.planner.plan` ran it (planner, first skeleton, ...)
    skeleton_stage: dict[str, Any] = field(default_factory=dict)

    @property
    def skeleton(self) -> Skeleton | None:
        """The skeleton the plan binds (None without a plan)."""
        return self.searched[self.plan.skeleton_index] if self.plan is not None else None

    def to_json(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "plan": self.plan.to_json() if self.plan else None,
            "cost": self.cost,
            "reward": self.reward,
            "best_over_time": [list(p) for p in self.best_over_time],
            "stats": dict(self.stats),
            "skeletons": [s.to_json() for s in self.skeletons],
            "reason": self.reason,
        }
