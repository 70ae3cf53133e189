"""Symbolic cook problems: N bodies on the table, every one washed on the sink and cooked on the stove."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from domains.symbolic import body_names, pick_place_problem


def problem_pddl(
    bodies: Sequence[str] | int = 1,
    *,
    name: str | None = None,
    regions: Sequence[str] = ("table", "sink", "stove"),
    supports: Mapping[str, str | None] | str = "table",
    goal: Sequence[Sequence[str]] | None = None,
    **_geometry: object,
) -> str:
    """The PDDL problem for ``bodies`` (a count or names): by default all on the table, every one to be
    cooked; regions named like ``sink``/``stove`` wash/cook. Geometry keywords (``seed``...) are ignored."""
    bs = body_names(bodies)
    goal = [["Cooked", b] for b in bs] if goal is None else goal  # an empty goal stays empty: an error
    kinds = [f"(Sink {r})" for r in regions if "sink" in r] + [
        f"(Stove {r})" for r in regions if "stove" in r
    ]
    return pick_place_problem("cook", bs, regions, supports=supports, goal=goal, extra_init=kinds, name=name)
