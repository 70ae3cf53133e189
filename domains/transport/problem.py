"""Symbolic transport problems: N bodies on region1, the goal ``(On body1 region2)`` (domains/CONTRACT.md)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from domains.symbolic import body_names, pick_place_problem


def problem_pddl(
    bodies: Sequence[str] | int = 1,
    *,
    name: str | None = None,
    regions: Sequence[str] = ("region1", "region2"),
    supports: Mapping[str, str | None] | str = "region1",
    goal: Sequence[Sequence[str]] | None = None,
    **_geometry: object,
) -> str:
    """The PDDL problem for ``bodies`` (a count or names; the first is the target): by default all on
    region1, goal ``(On body1 region2)``; a custom scene gives its own regions, supports and goal. Geometry
    keywords such as ``seed`` only shape the concrete scene and are accepted and ignored."""
    bs = body_names(bodies)
    # None means "the family's goal"; an empty goal given by a user is an error (pick_place_problem says so)
    goal = [["On", bs[0], "region2"]] if goal is None else goal
    return pick_place_problem("transport", bs, regions, supports=supports, goal=goal, name=name)
