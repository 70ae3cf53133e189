"""The search tree as the recording sees it: a cheap mirror of the observer's events, flushed in batches.

The search can add thousands of nodes and visits per second; logging the graph on every event would
cost more than the search. :class:`TreeMirror` only updates dictionaries on each event and says when a
snapshot is due: at most every ``min_interval_s``, and then only when the tree grew by ``growth`` (a
fraction) or ``max_interval_s`` passed with changes. Growth-triggered snapshots keep the total logged
size near ``O(n log n)`` for a tree of ``n`` nodes, time-triggered ones keep visits and values fresh.
"""

from __future__ import annotations

from dataclasses import dataclass, field

KIND_COLORS: dict[str, tuple[int, int, int]] = {
    "root": (200, 200, 200),
    "decision": (80, 140, 230),
    "transition": (240, 160, 60),
    "success": (60, 190, 90),
    "failure": (220, 60, 60),
}
OTHER_COLOR = (160, 160, 160)


@dataclass
class NodeInfo:
    parent: int | None
    kind: str
    label: str
    visits: int = 0
    value: float = 0.0


@dataclass
class Snapshot:
    """What one ``GraphNodes`` + ``GraphEdges`` log carries."""

    node_ids: list[str]
    labels: list[str]
    colors: list[tuple[int, int, int]]
    radii: list[float]
    edges: list[tuple[str, str]]
    total_nodes: int  # nodes in the tree (the snapshot may show fewer: see ``max_nodes``)


@dataclass
class TreeMirror:
    """Nodes by id, in creation order; ``max_nodes`` caps what a snapshot shows (the viewer's layout
    slows down beyond a few thousand nodes); the count of all nodes is kept regardless."""

    min_interval_s: float = 0.1
    max_interval_s: float = 2.0
    growth: float = 0.1
    max_nodes: int = 5000
    nodes: dict[int, NodeInfo] = field(default_factory=dict)
    _dirty: bool = False
    _last_flush_t: float = float("-inf")
    _last_flush_n: int = 0

    def add(self, node_id: int, parent_id: int | None, kind: str, label: str) -> None:
        self.nodes[node_id] = NodeInfo(parent_id, kind, label)
        self._dirty = True

    def update(self, node_id: int, visits: int, value: float) -> None:
        node = self.nodes.get(node_id)
        if node is None:  # an event for a node we never saw: keep it visible rather than drop it
            node = self.nodes[node_id] = NodeInfo(None, "unknown", str(node_id))
        node.visits = visits
        node.value = value
        self._dirty = True

    def __len__(self) -> int:
        return len(self.nodes)

    def due(self, now: float) -> bool:
        """Whether a snapshot should be logged at time ``now`` (seconds, monotonic)."""
        if not self._dirty:
            return False
        since = now - self._last_flush_t
        if since < self.min_interval_s:
            return False
        grown = len(self.nodes) >= max(self._last_flush_n + 1, self._last_flush_n * (1.0 + self.growth))
        return grown or since >= self.max_interval_s

    def snapshot(self, now: float) -> Snapshot:
        """The graph to log now; marks the mirror clean."""
        self._dirty = False
        self._last_flush_t = now
        self._last_flush_n = len(self.nodes)
        shown = list(self.nodes.items())[: self.max_nodes]
        shown_ids = {i for i, _ in shown}
        ids, labels, colors, radii, edges = [], [], [], [], []
        for i, n in shown:
            sid = str(i)
            ids.append(sid)
            labels.append(f"{n.label}\nN={n.visits} V={n.value:.2f}")
            colors.append(KIND_COLORS.get(n.kind, OTHER_COLOR))
            radii.append(4.0 + min(n.visits, 400) ** 0.5)  # busier nodes are drawn bigger
            if n.parent is not None and n.parent in shown_ids:
                edges.append((str(n.parent), sid))
        return Snapshot(ids, labels, colors, radii, edges, len(self.nodes))
