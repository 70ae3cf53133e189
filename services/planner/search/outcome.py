"""How a search ended, for a person: each skeleton's report (visits, depth reached, what failed most) and,
when no plan was found, the one line that says why and what would help."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from .result import SkeletonReport
from .source import SkeletonSource, StaticSource

if TYPE_CHECKING:
    from .tree import Node


def skeleton_reports(root: Node) -> list[SkeletonReport]:
    """The report of every skeleton the root admitted, completed from its tallies."""
    reports = []
    for child in root.children:
        entry = child.entry
        assert entry is not None
        entry.report.visits = child.visits
        entry.report.failures = sum(entry.failure_counts.values())
        if entry.failure_counts:
            stream = max(entry.failure_counts, key=lambda s: entry.failure_counts[s])
            reason = max(
                (k for k in entry.reason_counts if k[0] == stream), key=lambda k: entry.reason_counts[k]
            )
            entry.report.top_stream, entry.report.top_reason = stream, reason[1]
        reports.append(entry.report)
    return reports


def failure_reason(
    why: str,
    reports: Sequence[SkeletonReport],
    *,
    source: SkeletonSource,
    dead: Sequence[str],
    failures: dict[tuple[str, str], int],
    unavailable: str | None,
    unsolvable: str | None,
    budget_s: float,
    iterations: int,
    max_nodes: int,
) -> str:
    """Why a search that stopped for ``why`` found no plan. ``dead``: why skeletons can never be bound;
    ``failures``: (stream, reason) -> count over the whole search."""
    if why == "evaluator unavailable":
        return f"stream evaluation stopped: {unavailable}"
    if why == "unsolvable":
        return f"no plan can exist: {unsolvable}"
    if not reports:
        if unsolvable:
            return f"no plan can exist: {unsolvable}"
        return (
            "no skeleton to search: the skeleton stage found no symbolic plan (check the goal and the PDDL)"
        )
    if why == "exhausted":
        return (
            f"no plan can exist among the {len(reports)} skeleton(s): "
            f"{'; '.join(dead) if dead else 'every one failed'}; {source.exhausted_reason}"
        )
    limit = {
        "budget": f"within {budget_s:g} s",
        "iterations": f"in {iterations} playouts",
        "node limit": f"before the tree reached max_nodes={max_nodes}",
    }.get(why, f"({why})")
    if isinstance(source, StaticSource):
        more = (
            " (all that were given: a larger k may offer other strategies)"
            if source.exhausted
            else " (more were available: a longer budget widens further)"
        )
    else:
        more = (
            f" (no more exist: {source.exhausted_reason})"
            if source.exhausted
            else " (more are planned on demand: a longer budget reaches further)"
        )
    deepest = max(reports, key=lambda r: (r.deepest / max(1, r.decisions), r.visits))
    line = (
        f"no concrete plan {limit}: tried {len(reports)} skeleton(s){more}; the deepest, skeleton "
        f"{deepest.index}, bound {deepest.deepest} of {deepest.decisions} decisions"
    )
    if failures:
        (stream, reason), count = max(failures.items(), key=lambda kv: kv[1])
        line += f"; most failures at {stream}: {reason} ({count}x)"
    return line
