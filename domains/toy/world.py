"""The toy world: bodies on a 1-D table, seen from the side (paper Fig. 1 in miniature).

The table runs along ``x``; a robot's shoulder sits left of it at ``SHOULDER``. Each body is a box of a
width and a height standing on the table at its pose (the ``x`` of its centre). Regions are intervals.
The geometry is deliberately simple but real: a grasp is refused when the arm's approach segment passes
through another body, a placement when the body would overlap another one, a transfer when the via
height of the motion does not clear what stands in between.

Values that cross the search (all JSON-able):
- pose: ``float`` (centre ``x``); conf: ``float`` (the hand's ``x``); grasp: ``"top"`` or ``"side"``;
- trajectory: ``{"kind": ..., "path": [[x, z], ...]}``;
- state: ``{"poses": {body: x | None}, "conf": x, "holding": None | {"body": b, "grasp": g}}``.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise
from typing import Any

SHOULDER = (-0.5, 0.4)  # (x, z) of the arm's shoulder
REACH = 1.6  # the longest shoulder-to-hand distance the arm can reach
GRASP_MARGIN = 0.02  # the hand stops this far above a body's top (top grasp)
SIDE_APPROACH = 0.12  # a side grasp slides in horizontally over this distance
HAND_CLEARANCE = 0.02  # a free hand's lowest point must clear obstacles by this much
REST_HEIGHT = 0.2  # height of a moving hand with zero detour (motion cost baseline)
GRASPS = ("top", "side")


@dataclass(frozen=True)
class Body:
    name: str
    x: float
    width: float
    height: float


@dataclass(frozen=True)
class Region:
    name: str
    lo: float
    hi: float


@dataclass(frozen=True)
class ToyWorld:
    """A fixed scene: bodies (with initial poses), regions, and the robot's home conf ``q0``."""

    bodies: tuple[Body, ...]
    regions: tuple[Region, ...]
    q0: float = -0.3
    goal_body: str = "body1"
    goal_region: str = "region2"

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"unknown body {name!r}; this world has {[b.name for b in self.bodies]}")

    def region(self, name: str) -> Region:
        for r in self.regions:
            if r.name == name:
                return r
        raise KeyError(f"unknown region {name!r}; this world has {[r.name for r in self.regions]}")

    def initial_state(self) -> dict[str, Any]:
        return {"poses": {b.name: b.x for b in self.bodies}, "conf": self.q0, "holding": None}

    def to_json(self) -> dict[str, Any]:
        return {
            "family": "toy",
            "bodies": [vars(b) for b in self.bodies],
            "regions": [vars(r) for r in self.regions],
            "q0": self.q0,
            "goal": [self.goal_body, self.goal_region],
        }

    @staticmethod
    def from_json(scene: dict[str, Any]) -> ToyWorld:
        """The world of a scene written by :meth:`to_json`;
        a malformed scene raises ValueError saying what."""
        try:
            bodies = tuple(
                Body(str(b["name"]), float(b["x"]), float(b["width"]), float(b["height"]))
                for b in scene["bodies"]
            )
            regions = tuple(Region(str(r["name"]), float(r["lo"]), float(r["hi"])) for r in scene["regions"])
            goal_body, goal_region = scene.get("goal", ["body1", "region2"])
            world = ToyWorld(bodies, regions, float(scene.get("q0", -0.3)), str(goal_body), str(goal_region))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(
                f"bad toy scene ({type(exc).__name__}: {exc}); expected ToyWorld.to_json()'s shape: "
                "bodies [{name, x, width, height}], regions [{name, lo, hi}], q0, goal"
            ) from exc
        world.body(world.goal_body), world.region(world.goal_region)  # both must exist (KeyError names them)
        return world


def supported(world: ToyWorld, body: str, x: float, region: str) -> bool:
    b, r = world.body(body), world.region(region)
    return r.lo <= x - b.width / 2 and x + b.width / 2 <= r.hi


def overlapping(world: ToyWorld, state: dict[str, Any], body: str, x: float) -> str | None:
    """The first other body on the table that ``body`` at ``x`` would overlap, else None."""
    b = world.body(body)
    for other, ox in state["poses"].items():
        if other == body or ox is None:
            continue
        o = world.body(other)
        if abs(ox - x) < (b.width + o.width) / 2:
            return other
    return None


def _segment_hits_box(
    p: tuple[float, float], q: tuple[float, float], lo: float, hi: float, top: float
) -> bool:
    """Does the segment p-q pass through the box [lo, hi] x [0, top]? (clip in x, compare heights)"""
    (x0, z0), (x1, z1) = p, q
    if x1 < x0:
        (x0, z0), (x1, z1) = (x1, z1), (x0, z0)
    a, b = max(lo, x0), min(hi, x1)
    if a > b:
        return False
    if x1 == x0:
        return min(z0, z1) < top
    za = z0 + (z1 - z0) * (a - x0) / (x1 - x0)
    zb = z0 + (z1 - z0) * (b - x0) / (x1 - x0)
    return min(za, zb) < top


def reach_failure(world: ToyWorld, state: dict[str, Any], body: str, x: float, grasp: str) -> str | None:
    """Why the arm cannot hold ``body`` at ``x`` with ``grasp`` in ``state`` (None when it can).

    Top grasp: the forearm runs straight from the shoulder to just above the body's top; side grasp: the
    hand slides in horizontally at half the body's height from the robot's side. Either is blocked by
    any other body the segment passes through (paper Fig. 1: the tall body in front).
    """
    b = world.body(body)
    if grasp == "top":
        hand = (x, b.height + GRASP_MARGIN)
        approach = (SHOULDER, hand)
    elif grasp == "side":
        hand = (x - b.width / 2, b.height / 2)
        approach = ((hand[0] - SIDE_APPROACH, hand[1]), hand)
    else:
        return f"unknown grasp {grasp!r}"
    dist = ((hand[0] - SHOULDER[0]) ** 2 + (hand[1] - SHOULDER[1]) ** 2) ** 0.5
    if dist > REACH:
        return f"{body} at x={x:.3f} is out of reach ({dist:.2f} > {REACH})"
    blocking = reach_blockers(world, state, body, approach)
    if blocking:
        return f"{grasp} grasp of {body} blocked by {blocking[0]}"
    return None


def grasp_approach(
    world: ToyWorld, body: str, x: float, grasp: str
) -> tuple[tuple[float, float], tuple[float, float]]:
    b = world.body(body)
    if grasp == "top":
        return SHOULDER, (x, b.height + GRASP_MARGIN)
    hand = (x - b.width / 2, b.height / 2)
    return (hand[0] - SIDE_APPROACH, hand[1]), hand


def reach_blockers(world: ToyWorld, state: dict[str, Any], body: str, approach) -> list[str]:
    """Every other body that the arm's approach segment passes through (sorted by name)."""
    out = []
    for other, ox in sorted(state["poses"].items()):
        if other == body or ox is None:
            continue
        o = world.body(other)
        if _segment_hits_box(*approach, ox - o.width / 2, ox + o.width / 2, o.height):
            out.append(other)
    return out


def clearance_needed(world: ToyWorld, state: dict[str, Any], x0: float, x1: float, held: str | None) -> float:
    """The lowest via height at which the hand (and what it holds) passes over everything between."""
    lo, hi = min(x0, x1), max(x0, x1)
    hang = world.body(held).height if held else 0.0
    need = REST_HEIGHT
    for other, ox in state["poses"].items():
        if other == held or ox is None:
            continue
        o = world.body(other)
        if ox + o.width / 2 >= lo and ox - o.width / 2 <= hi:
            need = max(need, o.height + hang + HAND_CLEARANCE)
    return need


def path_length(path: list[list[float]]) -> float:
    return sum(((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2) ** 0.5 for a, b in pairwise(path))
