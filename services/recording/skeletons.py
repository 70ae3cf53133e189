"""The skeletons table of a recording: one row per skeleton, growing as skeletons arrive.

Skeletons come either all at once (``JobRecording.skeletons(list)``, the skeleton stage's result) or one by
one (the observer's ``on_skeleton_added``, as a streaming skeleton stage or the root's progressive widening
hands them to the search). A row records when its skeleton entered the search, so the table reads as the
search's history: which arrangements of actions it tried, in which order. Pure Python, no Rerun.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

MAX_STEPS_CHARS = 400  # a 6-body cook skeleton spells ~40 actions: cut the row, not the table


@dataclass
class SkeletonRow:
    index: int
    cost: float
    actions: int
    steps: str
    searched_at: float | None = None  # search_time (s) when it entered the search, None: not yet


def _row(index: int, skeleton: Any) -> SkeletonRow:
    acts = list(getattr(skeleton, "actions", ()) or ())
    steps = ", ".join(str(a) for a in acts)
    if len(steps) > MAX_STEPS_CHARS:
        steps = steps[: MAX_STEPS_CHARS - 1] + "…"
    try:
        cost = float(getattr(skeleton, "cost", math.nan))
    except (TypeError, ValueError):
        cost = math.nan
    return SkeletonRow(int(getattr(skeleton, "index", index)), cost, len(acts), steps.replace("|", "\\|"))


@dataclass
class SkeletonTable:
    rows: dict[int, SkeletonRow] = field(default_factory=dict)
    dirty: bool = False

    def found(self, skeletons: list[Any]) -> None:
        """Skeletons the skeleton stage returned (not searched yet, unless a row says so already)."""
        for i, s in enumerate(skeletons):
            row = _row(i, s)
            old = self.rows.get(row.index)
            if old is not None:
                row.searched_at = old.searched_at
            self.rows[row.index] = row
        self.dirty = True

    def searched(self, index: int, skeleton: Any, at_s: float) -> None:
        """Skeleton ``index`` entered the search at ``at_s`` seconds (the row appears if it is new)."""
        row = self.rows.get(index)
        if row is None:
            row = self.rows[index] = _row(index, skeleton)
            row.index = index
        if row.searched_at is None:
            row.searched_at = at_s
        self.dirty = True

    def __len__(self) -> int:
        return len(self.rows)

    def ordered(self) -> list[SkeletonRow]:
        return [self.rows[i] for i in sorted(self.rows)]

    def costs(self) -> list[float]:
        return [r.cost for r in self.ordered()]

    def markdown(self) -> str:
        rows = self.ordered()
        searched = sum(1 for r in rows if r.searched_at is not None)
        lines = [
            f"**{len(rows)} skeleton{'s' if len(rows) != 1 else ''}**, {searched} in the search "
            "(cheapest optimistic cost first; the search admits more as it widens its root)",
            "",
            "| # | cost | actions | in the search since | steps |",
            "|---:|---:|---:|---:|---|",
        ]
        for r in rows:
            since = "–" if r.searched_at is None else f"{r.searched_at:.2f} s"
            lines.append(f"| {r.index} | {r.cost:g} | {r.actions} | {since} | {r.steps} |")
        return "\n".join(lines)
