"""The search as the recording logs it: the tree (throttled snapshots), the skeletons table, the search's
numbers and the stream failures (sampled, all counted). The caller (``JobRecording``) holds the lock."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import rerun as rr

from services.recording import paths
from services.recording.skeletons import SkeletonTable
from services.recording.timelines import SearchTimelines
from services.recording.tree import TreeMirror

FAILURE_LINES_PER_S = 20.0  # stream failures can come by the thousand: log a sample, count them all
METRIC_INTERVAL_S = 0.1
LABELLED_NODES = 60
SNAPSHOT_DUTY = 20.0  # tree snapshots take at most about 1/20 of the search's wall time
SKELETON_TABLE_INTERVAL_S = 0.25  # the skeletons table is re-logged whole: at most this often


class SearchLog:
    """``tree_interval_s`` is the shortest gap between two snapshots of the search tree (see
    :class:`~services.recording.tree.TreeMirror`); the gap also grows to ``snapshot_duty`` times the last
    snapshot's own cost (0 turns that off), so that snapshots of a big tree stay under about 5% of the
    search's time; ``max_graph_nodes`` caps the nodes a snapshot shows."""

    def __init__(
        self,
        timelines: SearchTimelines,
        *,
        tree_interval_s: float,
        max_graph_nodes: int,
        snapshot_duty: float,
    ) -> None:
        self._tl = timelines
        self._tree_interval_s = tree_interval_s
        self._snapshot_duty = snapshot_duty
        self.tree = TreeMirror(min_interval_s=tree_interval_s, max_nodes=max_graph_nodes)
        self.skeleton_table = SkeletonTable()
        self._skeletons_logged_t = float("-inf")
        self._last_metric_t = float("-inf")
        self._last_stats: tuple[float, float, float] | None = None  # (t, iterations, evaluations)
        self._failures: dict[str, int] = {}
        self._failure_tokens = FAILURE_LINES_PER_S
        self._failure_t = timelines.t0
        self._failures_untold = 0

    # ------------------------------------------------------------------ the tree

    def node_added(self, node_id: int, parent_id: int | None, kind: str, label: str) -> None:
        self.tree.add(node_id, parent_id, kind, label)
        self.flush_tree()

    def visit(self, node_id: int, visits: int, value: float) -> bool:
        """Note a visit or backup in the mirror (no Rerun call); False for a node the mirror does not know."""
        node = self.tree.nodes.get(node_id)
        if node is None:
            return False
        node.visits, node.value = visits, value
        self.tree.changed.add(node_id)
        self.tree.dirty = True
        return True

    def flush_tree(self, force: bool = False) -> None:
        now = time.monotonic()
        if not (force and self.tree.dirty) and not self.tree.due(now):
            return
        snap = self.tree.snapshot(now)
        self._tl.now()
        # nodes as column arrays and edges as an (n, 2) string array take the SDK's vectorised paths
        # (a list of edge pairs costs about 30 us per edge)
        self._tl.rec.log(
            paths.TREE,
            rr.GraphNodes(
                snap.node_ids,
                labels=snap.labels,
                colors=np.asarray(snap.colors, np.uint8).reshape(-1, 3),
                radii=np.asarray(snap.radii, np.float32),
                # beyond a few dozen nodes the labels overlap into a blur: hover shows them
                show_labels=len(snap.node_ids) <= LABELLED_NODES,
            ),
            rr.GraphEdges(np.asarray(snap.edges, dtype=str).reshape(-1, 2), graph_type="directed"),
        )
        self._tl.scalar(paths.TREE_NODES, snap.total_nodes)
        # adaptive throttle: a big tree's snapshot costs milliseconds; keep snapshots under 1/snapshot_duty
        # of the search's time by spacing them at least snapshot_duty times their own cost apart
        cost = time.monotonic() - now
        self.tree.min_interval_s = max(self._tree_interval_s, self._snapshot_duty * cost)

    # ------------------------------------------------------------------ playouts and skeletons

    def iteration(self, iteration: int, stats: dict[str, Any]) -> None:
        """A playout finished: advance the ``iteration`` timeline, log the search's numbers (throttled)."""
        self._tl.iteration = int(iteration)
        self.flush_tree()
        now = time.monotonic()
        if now - self._last_metric_t < METRIC_INTERVAL_S:
            return
        self._last_metric_t = now
        self._tl.now()
        for key, value in stats.items():
            if isinstance(value, bool) or not isinstance(value, int | float) or key == "tree_nodes":
                continue
            entity = paths.metric(key, default_group="progress")
            if entity is not None:
                self._tl.scalar(entity, value)
        evaluations = float(stats.get("evaluations", 0) or 0)
        iterations = self._tl.iteration
        if self._last_stats is not None and now > self._last_stats[0]:
            t, it, ev = self._last_stats
            self._tl.scalar(paths.ITERATIONS_PER_S, (iterations - it) / (now - t))
            self._tl.scalar(paths.EVALUATIONS_PER_S, (evaluations - ev) / (now - t))
        self._last_stats = (now, float(iterations), evaluations)
        root = self.tree.nodes.get(0)
        if root is not None:
            self._tl.scalar(paths.ROOT_VALUE, root.value)
        self.flush_skeletons()

    def skeletons(self, skeletons: Sequence[Any]) -> None:
        self.skeleton_table.found(list(skeletons))
        self.flush_skeletons(force=True)
        self._tl.text(paths.LOG_SEARCH, f"{len(skeletons)} skeletons from the skeleton stage")

    def skeleton_added(self, index: int, skeleton: Any) -> None:
        cost = getattr(skeleton, "cost", math.nan)
        self._tl.text(paths.LOG_SEARCH, f"skeleton {index} admitted (cost {float(cost):g}): {skeleton}")
        self._tl.now()
        self._tl.scalar(paths.SKELETONS_ADMITTED, index + 1)
        self.skeleton_table.searched(int(index), skeleton, self._tl.elapsed())
        self.flush_skeletons()

    def flush_skeletons(self, force: bool = False) -> None:
        """Re-log the skeletons table and the cost chart when they changed (throttled: the table is whole)."""
        table = self.skeleton_table
        now = time.monotonic()
        if not table.dirty or (not force and now - self._skeletons_logged_t < SKELETON_TABLE_INTERVAL_S):
            return
        table.dirty = False
        self._skeletons_logged_t = now
        self._tl.now()
        self._tl.rec.log(paths.SKELETONS, rr.TextDocument(table.markdown(), media_type="text/markdown"))
        if len(table):
            self._tl.rec.log(paths.SKELETON_COSTS, rr.BarChart(table.costs()))

    # ------------------------------------------------------------------ failures and plans

    def failure(self, stream: str, reason: str) -> None:
        """Every failure is counted (``metrics/failures/<stream>``); the log gets at most
        ``FAILURE_LINES_PER_S`` lines a second, then a line saying how many it left out."""
        self._failures[stream] = self._failures.get(stream, 0) + 1
        now = time.monotonic()
        self._failure_tokens = min(
            FAILURE_LINES_PER_S, self._failure_tokens + (now - self._failure_t) * FAILURE_LINES_PER_S
        )
        self._failure_t = now
        if self._failure_tokens < 1.0:
            self._failures_untold += 1
            return
        self._failure_tokens -= 1.0
        self._tell_untold()
        self._tl.text(paths.LOG_FAILURES, f"{stream}: {reason}", "WARN")
        self._tl.scalar(paths.failures(stream), self._failures[stream])

    def _tell_untold(self) -> None:
        if self._failures_untold:
            self._tl.text(paths.LOG_FAILURES, f"({self._failures_untold} more failures not shown)", "DEBUG")
            self._failures_untold = 0

    def improved(self, cost: float) -> None:
        self._tl.text(paths.LOG_SEARCH, f"plan found, cost {float(cost):.3f}")
        self._tl.scalar(paths.BEST_COST, cost)

    def finish(self) -> None:
        """The last tree snapshot, the last table and the count of failures left out of the log."""
        if len(self.tree):
            self.flush_tree(force=True)
        self.flush_skeletons(force=True)
        self._tell_untold()
