"""Adds nodes to the tree: numbers them, tells the observer, admits skeletons at the root and ends
branches in failure leaves (with the tallies a failed search's reason is made of); and what the makers of
new children (:mod:`.decisions`, :mod:`.transitions`) work with."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..domain_model import DomainModel
from ..skeleton import Skeleton
from .cache import EvalCache
from .config import SearchConfig
from .failure_hints import FailureHints
from .model_view import ModelView
from .observer import Notifier
from .result import ConcreteStep, SkeletonReport
from .reward import reward
from .samples import OutputCounts
from .segments import split, unbound_placeholder
from .tree import FAILURE, TRANSITION, Node, SkeletonEntry
from .worlds import StreamWorlds


class TreeBuilder:
    def __init__(self, config: SearchConfig, notify: Notifier, kind: Callable[[str], Any]) -> None:
        self.config = config
        self.notify = notify
        self.kind = kind  # a stream's decision kind: where a skeleton's levels begin
        self.nodes = 0  # nodes made so far (the next one's id)
        self.entries: list[SkeletonEntry] = []  # the skeletons admitted at the root, in order
        self.failures: dict[tuple[str, str], int] = {}  # (stream, reason) -> failure leaves, whole search

    def node(
        self,
        kind: str,
        *,
        parent: Node | None,
        entry: SkeletonEntry | None,
        seg: int,
        state: Any,
        state_digest: str,
        bindings: dict[str, Any],
        cost: float,
        depth: int,
        label: Callable[[], str],
    ) -> Node:
        """A new node below ``parent`` at segment ``seg`` of ``entry``'s skeleton, in ``state``, with what
        its path bound (``bindings``, motion ``cost``, ``depth`` decisions); ``label`` runs when observed."""
        node = Node(self.nodes, kind, parent, entry, seg, state, state_digest, bindings, cost, depth)
        self.nodes += 1
        if parent is not None:
            node.rank = len(parent.children)
            parent.children.append(node)
        if entry is not None and depth > entry.report.deepest:
            entry.report.deepest = depth
        if self.notify.active:
            self.notify("on_node_added", node.id, parent.id if parent else None, kind, label())
        return node

    def admit(self, skeleton: Skeleton, root: Node) -> Node:
        """``skeleton`` as the root's next child: its levels (see .segments) and its first transition."""
        index = len(self.entries)
        segments = split(skeleton, lambda s: self.kind(s) is not None)
        report = SkeletonReport(index=index, cost=skeleton.cost, decisions=len(segments) // 2)
        entry = SkeletonEntry(index, skeleton, segments, report, problem=unbound_placeholder(segments))
        self.entries.append(entry)
        self.notify("on_skeleton_added", index, skeleton)
        return self.node(
            TRANSITION,
            parent=root,
            entry=entry,
            seg=0,
            state=root.state,
            state_digest=root.state_digest,
            bindings={},
            cost=0.0,
            depth=0,
            label=lambda: f"skeleton {index} (cost {skeleton.cost:g})",
        )

    def fail(
        self, parent: Node, stream: str, reason: str, cost: float, records: tuple[ConcreteStep, ...]
    ) -> Node:
        """A failure leaf below ``parent``: ``stream`` failed for ``reason`` after binding ``records``."""
        entry = parent.entry
        assert entry is not None
        entry.note_failure(stream, reason)
        self.failures[(stream, reason)] = self.failures.get((stream, reason), 0) + 1
        self.notify("on_failure", stream, reason)
        node = self.node(
            FAILURE,
            parent=parent,
            entry=entry,
            seg=parent.seg,
            state=parent.state,
            state_digest=parent.state_digest,
            bindings=parent.bindings,
            cost=cost,
            depth=parent.depth,
            label=lambda: f"{stream}: {reason}",
        )
        node.reason = f"{stream}: {reason}"
        node.records = records
        node.reward = reward(parent.depth, entry.decisions, cost, False, self.config.motion_scale)
        return node


class Expander:
    """What NEW-CHILD works with: the base of :mod:`.decisions` and :mod:`.transitions`."""

    def __init__(
        self,
        config: SearchConfig,
        model: DomainModel,
        view: ModelView,
        worlds: StreamWorlds,
        cache: EvalCache,
        counts: OutputCounts,
        hints: FailureHints,
        tree: TreeBuilder,
    ) -> None:
        self.config = config
        self.model = model
        self.view = view  # decision kinds, objects' values, discrete choices
        self.worlds = worlds  # which world a stream's result belongs to
        self.cache = cache
        self.counts = counts  # outputs of stream instances whose generators ended (see .samples)
        self.hints = hints  # what failures teach (see .failure_hints)
        self.tree = tree
