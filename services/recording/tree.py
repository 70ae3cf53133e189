"""The search tree as the recording sees it: a cheap mirror of the observer's events, flushed in batches.

Each node is drawn in its kind's colour (:data:`KIND_COLORS`), shaded by its mean reward
(:func:`node_color`), sized by its visits and labelled with both.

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
# the search's rewards (services/planner/search/reward.py): failed playouts score in [0, 0.2] (deeper is
# higher), playouts that found a plan above 1.1. A node's shade says which: pale (shallow failures only),
# its kind's full colour (playouts through it got deep), darker (a plan was found below it).
DEEP_VALUE = 0.2
PLAN_VALUE = 1.0
PALEST = 0.3  # share of the kind's colour in the palest shade (the rest is white)
PLAN_DARKEN = 0.35  # share of black mixed into a node that has a plan below it


def node_color(kind: str, value: float) -> tuple[int, int, int]:
    """The node's kind as its hue, its mean reward as its shade (see ``DEEP_VALUE`` and ``PLAN_VALUE``)."""
    r, g, b = KIND_COLORS.get(kind, OTHER_COLOR)
    if value > PLAN_VALUE:
        dark = 1.0 - PLAN_DARKEN
        return round(r * dark), round(g * dark), round(b * dark)
    share = PALEST + (1.0 - PALEST) * min(1.0, max(0.0, value) / DEEP_VALUE)
    return round(255 - (255 - r) * share), round(255 - (255 - g) * share), round(255 - (255 - b) * share)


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
    slows down beyond a few thousand nodes); the count of all nodes is kept regardless.

    A snapshot formats only the nodes added or changed since the previous one (a playout touches one
    path of the tree), so its cost is a list copy plus those nodes.
    """

    @staticmethod
    def _label(n: NodeInfo) -> str:
        return f"{n.label}\nN={n.visits} V={n.value:.2f}"

    @staticmethod
    def _radius(n: NodeInfo) -> float:
        root: float = min(n.visits, 400) ** 0.5
        return 4.0 + root  # busier nodes are drawn bigger

    min_interval_s: float = 0.1
    max_interval_s: float = 2.0
    growth: float = 0.25
    max_nodes: int = 5000
    nodes: dict[int, NodeInfo] = field(default_factory=dict)
    dirty: bool = False
    _last_flush_t: float = float("-inf")
    _last_flush_n: int = 0
    _order: dict[int, int] = field(default_factory=dict)  # node id -> position in the snapshot lists
    _ids: list[str] = field(default_factory=list)
    _labels: list[str] = field(default_factory=list)
    _colors: list[tuple[int, int, int]] = field(default_factory=list)
    _radii: list[float] = field(default_factory=list)
    _edges: list[tuple[str, str]] = field(default_factory=list)
    _new: list[int] = field(default_factory=list)  # added since the last snapshot
    changed: set[int] = field(default_factory=set)  # visits or value changed since the last snapshot

    def add(self, node_id: int, parent_id: int | None, kind: str, label: str) -> None:
        self.nodes[node_id] = NodeInfo(parent_id, kind, label)
        self._new.append(node_id)
        self.dirty = True

    def update(self, node_id: int, visits: int, value: float) -> None:
        node = self.nodes.get(node_id)
        if node is None:  # an event for a node we never saw: keep it visible rather than drop it
            self.add(node_id, None, "unknown", str(node_id))
            node = self.nodes[node_id]
        node.visits = visits
        node.value = value
        self.changed.add(node_id)
        self.dirty = True

    def __len__(self) -> int:
        return len(self.nodes)

    def due(self, now: float) -> bool:
        """Whether a snapshot should be logged at time ``now`` (seconds, monotonic)."""
        if not self.dirty:
            return False
        since = now - self._last_flush_t
        if since < self.min_interval_s:
            return False
        grown = len(self.nodes) >= max(self._last_flush_n + 1, self._last_flush_n * (1.0 + self.growth))
        return grown or since >= self.max_interval_s

    def snapshot(self, now: float) -> Snapshot:
        """The graph to log now; marks the mirror clean."""
        self.dirty = False
        self._last_flush_t = now
        self._last_flush_n = len(self.nodes)
        # swap the pending sets first: an observer call from another thread then lands in the fresh ones
        new, self._new = self._new, []
        changed, self.changed = self.changed, set()
        for i in new:
            if len(self._ids) >= self.max_nodes:
                break
            n = self.nodes[i]
            self._order[i] = len(self._ids)
            self._ids.append(str(i))
            self._labels.append(self._label(n))
            self._colors.append(node_color(n.kind, n.value))
            self._radii.append(self._radius(n))
            if n.parent is not None and n.parent in self._order:
                self._edges.append((str(n.parent), str(i)))
        for i in changed:
            pos = self._order.get(i)
            if pos is not None:
                n = self.nodes[i]
                self._labels[pos] = self._label(n)
                self._radii[pos] = self._radius(n)
                self._colors[pos] = node_color(n.kind, n.value)
        return Snapshot(
            list(self._ids),
            list(self._labels),
            list(self._colors),
            list(self._radii),
            list(self._edges),
            len(self.nodes),
        )
