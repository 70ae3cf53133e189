"""Closed subtrees: nodes below which no playout can evaluate anything new.

A terminal node is closed. An inner node is closed once it cannot get another child (a discrete decision
whose choices are all taken, a decision over a stream instance whose outputs ran out, a transition whose
streams all repeat what its children already took: see :mod:`.samples`) and every child is closed. The
search never selects a closed child, so it does not spend playouts re-walking exhausted discrete choices,
one-output streams or tests already known false; a skeleton whose top node is closed leaves the root like
a dead one. Where every child of a node that can still widen is closed, a visit still walks one of them
(the progressive-widening law counts visits before the next child): a cheap playout that evaluates nothing.
"""

from __future__ import annotations

from .tree import DECISION, ROOT, TRANSITION, Node


def can_widen(node: Node, discrete: bool) -> bool:
    """Could ``node`` ever get another child (progressive widening aside)? ``discrete``: a decision node
    over a discrete stream."""
    if node.kind == DECISION:
        if discrete:
            return node.choices is None or len(node.tried or ()) < len(node.choices)
        return not node.saturated
    if node.kind == TRANSITION:
        entry = node.entry
        assert entry is not None
        if not entry.segments[node.seg].streams:  # only actions: one child
            return not node.children
        return not node.saturated
    return node.kind == ROOT


def is_closed(node: Node, discrete: bool) -> bool:
    if node.terminal:
        return True
    if node.pending or node.kind == ROOT or can_widen(node, discrete):
        return False
    return all(c.closed for c in node.children)


def open_children(node: Node) -> list[Node]:
    return [c for c in node.children if not c.closed]
