"""Nodes of the extended decision tree (Fig. 3): the root over skeletons, then per skeleton alternating
decision and transition nodes, ending in terminal success or failure nodes."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ..skeleton import Skeleton
from .result import ConcreteStep, SkeletonReport
from .samples import Draws
from .segments import Segment

ROOT, DECISION, TRANSITION, SUCCESS, FAILURE = "root", "decision", "transition", "success", "failure"


@dataclass
class SkeletonEntry:
    """A skeleton admitted at the root, with its levels and failure tallies."""

    index: int
    skeleton: Skeleton
    segments: tuple[Segment, ...]
    report: SkeletonReport
    problem: str | None = None  # why the skeleton cannot be bound at all (malformed), else None
    dead: str | None = None  # why no binding can ever succeed (a certain failure), else None
    failure_counts: dict[str, int] = field(default_factory=dict)
    reason_counts: dict[tuple[str, str], int] = field(default_factory=dict)

    @property
    def decisions(self) -> int:
        return len(self.segments) // 2

    def note_failure(self, stream: str, reason: str) -> None:
        self.failure_counts[stream] = self.failure_counts.get(stream, 0) + 1
        key = (stream, reason)
        self.reason_counts[key] = self.reason_counts.get(key, 0) + 1


class Node:
    __slots__ = (
        "bindings",
        "children",
        "choices",
        "closed",
        "cost",
        "decision",
        "depth",
        "draws",
        "entry",
        "expansions",
        "id",
        "kind",
        "origins",
        "parent",
        "pending",
        "pool",
        "rank",
        "reason",
        "records",
        "reward",
        "saturated",
        "seg",
        "state",
        "state_digest",
        "tried",
        "value_sum",
        "visits",
    )

    def __init__(
        self,
        node_id: int,
        kind: str,
        parent: Node | None,
        entry: SkeletonEntry | None,
        seg: int,
        state: Any,
        state_digest: str,
        bindings: dict[str, Any],
        cost: float,
        depth: int,
    ) -> None:
        self.id = node_id
        self.kind = kind
        self.parent = parent
        self.entry = entry
        self.seg = seg  # index into entry.segments (decision / transition nodes)
        self.state = state
        self.state_digest = state_digest
        self.bindings = bindings  # placeholder -> concrete value, everything bound on the path
        # placeholder -> (stream step, concrete inputs, digest of the state it was evaluated in): an action
        # that uses it in another state has it verified first (a trajectory checked before bodies moved)
        self.origins: dict[str, tuple[Any, tuple[Any, ...], str]] = (
            parent.origins if parent is not None else {}
        )
        self.cost = cost  # motion cost accumulated on the path
        self.depth = depth  # decisions bound on the path
        self.children: list[Node] = []
        self.rank = 0  # position among the parent's children
        self.visits = 0
        self.value_sum = 0.0
        self.pending = 0  # children being created by playouts in flight
        self.expansions = 0  # expansions started here (the sample number of the next one)
        self.choices: list[Any] | None = None  # discrete decisions: the whole output space
        self.tried: set[str] | None = None  # discrete decisions: choices already taken (never repeated)
        self.decision: Any = None  # transition nodes under a decision: the chosen output tuple
        self.records: tuple[ConcreteStep, ...] = ()  # concrete steps bound on the edge into this node
        self.reward = 0.0  # terminal nodes
        self.reason: str | None = None  # failure nodes
        self.closed = kind in (SUCCESS, FAILURE)  # nothing new can be evaluated below (see .closure)
        self.saturated = False  # no new child can differ from the existing ones (see .samples)
        self.draws: Draws | None = None  # transition nodes: samples of each instance its children took
        # decisions over an ended generator: (its cost, the outputs not chosen yet)
        self.pool: tuple[float, list[Any]] | None = None

    @property
    def terminal(self) -> bool:
        return self.kind in (SUCCESS, FAILURE)

    @property
    def value(self) -> float:
        return self.value_sum / self.visits if self.visits else 0.0

    def widening_allows(self, alpha: float) -> bool:
        """PW law (Alg. 8) in count form: at most floor(M^alpha) children (created or in creation)."""
        limit: int = math.floor(self.visits**alpha)
        return len(self.children) + self.pending < limit
