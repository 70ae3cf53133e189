"""The tree policy (Alg. 3, 4, 8, eq. 14): which node may get a new child, and which child a playout walks.

EXPAND-TEST is progressive widening: a node may have ``floor(visits ** alpha)`` children, created or in
creation (the root's count is its work, see :mod:`.admission`, or its visits); a discrete decision takes
each of its choices once; a transition of actions only has one child. CHILD-SELECT is UCB1 over mean
values at the root and at decisions, LEAST-SELECT at transitions, never a closed child (see
:mod:`.closure`). The policy only reads the tree, apart from the closure it marks along a playout's path
(and a discrete decision's choices, cached on its node by :mod:`.model_view`).
"""

from __future__ import annotations

import math

from ..skeleton import StreamStep
from .admission import RootWork
from .closure import is_closed, open_children
from .config import SearchConfig
from .model_view import ModelView
from .tree import DECISION, ROOT, TRANSITION, Node


def live_skeletons(root: Node) -> list[Node]:
    """The root's skeletons that can still succeed and have something left to evaluate."""
    return [c for c in root.children if not c.closed and (c.entry is None or c.entry.dead is None)]


class TreePolicy:
    def __init__(self, config: SearchConfig, view: ModelView, root_work: RootWork) -> None:
        self.config = config
        self.view = view  # decision kinds and discrete choices
        self.root_work = root_work

    # ---- EXPAND-TEST (Alg. 3, Alg. 8) -------------------------------------------------------------
    def root_may_widen(self, root: Node) -> bool:
        """May the root take another skeleton? PW over the skeletons that can still succeed, counted in
        work (see .admission); a dead or closed one makes room for the next."""
        live = len(live_skeletons(root))
        if self.config.root_widening == "visits":  # Alg. 8 on the root's visits
            return not (live and live + root.pending >= math.floor(root.visits**self.config.root_alpha))
        return self.root_work.allows(live, root.pending, self.config.root_alpha)

    def expand_test(self, node: Node) -> bool:
        """May ``node`` (not the root: see :meth:`root_may_widen`) get a new child now?"""
        entry = node.entry
        assert entry is not None
        segment = entry.segments[node.seg]
        if node.kind == DECISION:
            step = segment.steps[0]
            assert isinstance(step, StreamStep)  # a decision segment starts with its free generator
            if self.view.kind(step.stream) == "discrete":
                choices = self.view.choices(node, step)
                # untried choices left; an empty output space still gets one (failure) child
                return len(node.tried or ()) < len(choices) or not (node.children or node.pending)
            return not node.saturated and node.widening_allows(self.config.alpha)
        if not segment.streams:  # only actions: deterministic, one child
            return not node.children and not node.pending
        return not node.saturated and node.widening_allows(self.config.transition_alpha)

    # ---- CHILD-SELECT (Alg. 4, eq. 14) ------------------------------------------------------------
    def select(self, node: Node) -> Node | None:
        # closed children are skipped; where all are closed but the node may still widen, a visit walks
        # one again (a cheap playout that evaluates nothing: it counts towards the node's widening, never
        # towards the root's), as Alg. 8 wants the visits before the next child
        children = live_skeletons(node) if node.kind == ROOT else (open_children(node) or node.children)
        if not children:
            return None
        if node.kind == TRANSITION:  # LEAST-SELECT
            return min(children, key=lambda c: c.visits)
        log_n = math.log(max(1, node.visits))
        c = self.config.ucb_c
        best, best_score = None, -math.inf
        for child in children:
            v = child.visits
            score = math.inf if v == 0 else child.value_sum / v + c * math.sqrt(log_n / v)
            if score > best_score:
                best, best_score = child, score
        return best

    # ---- closure ----------------------------------------------------------------------------------
    def close(self, path: list[Node]) -> None:
        """Closure, bottom-up along a playout's path (see :mod:`.closure`)."""
        for p in reversed(path):
            if not p.closed:
                p.closed = is_closed(p, p.kind == DECISION and self._discrete(p))

    def _discrete(self, node: Node) -> bool:
        assert node.entry is not None
        step = node.entry.segments[node.seg].steps[0]
        return isinstance(step, StreamStep) and self.view.kind(step.stream) == "discrete"
