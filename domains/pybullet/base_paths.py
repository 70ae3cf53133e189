"""Paths for the mobile base in the plane, around the obstacles' footprints grown by the robot's reach.

With the arm tucked, the pieces of the robot that can touch an obstacle (those at its height: the
platform against a counter) stay within ``reach`` of the base's centre whatever the yaw
(``PlanarPhase.footprints``). Outside every footprint grown by its reach the base may turn freely, so a
path there is a path of a point: the shortest one through the corners of the grown footprints (a
visibility graph). The base poses a plan drives between stand close to a counter, facing it, inside the
grown footprint; the path first slides out of it at the start's yaw (backwards first, then the other
directions) and slides into the goal the same way.

These are candidates: the caller checks every path densely (domains/pybullet/validity.py) before it uses
one, so nothing here needs to be exact, only useful.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Sequence

import numpy as np

CLEARANCE = 0.02  # metres added to every grown footprint: the graph's corners stand off it
EXIT_STEP = 0.05  # how far apart the exit points along a direction are tried
EXIT_MAX = 0.9  # the longest slide out of a footprint
# the directions tried, in degrees from straight backwards: back, back-left/right, sideways, ...
EXIT_TURNS = (0, 45, -45, 90, -90, 135, -135, 180)

Footprint = tuple[float, float, float, float, float, float]  # x, y, yaw, hx, hy, reach
_EXIT_STEPS = np.arange(EXIT_STEP, EXIT_MAX + 1e-9, EXIT_STEP).tolist()  # Python floats: no numpy per step


def _grown(fp: Sequence[Footprint]) -> list[tuple[float, float, float, float, float, float]]:
    """Each footprint as a rectangle (x, y, cos, sin, hx, hy) grown by its reach and the clearance (it
    contains the footprint's Minkowski sum with the reach's disc)."""
    return [
        (x, y, math.cos(t), math.sin(t), hx + r + CLEARANCE, hy + r + CLEARANCE) for x, y, t, hx, hy, r in fp
    ]


def _inside(rects, x: float, y: float, slack: float = 0.0) -> bool:
    for cx, cy, c, s, hx, hy in rects:
        u, v = (x - cx) * c + (y - cy) * s, -(x - cx) * s + (y - cy) * c
        if abs(u) < hx - slack and abs(v) < hy - slack:
            return True
    return False


def _crosses(rects, a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether segment a-b passes through the interior of a rectangle (Liang-Barsky clipping in each
    rectangle's frame; corners grazed are not crossings)."""
    for cx, cy, c, s, hx, hy in rects:
        ua, va = (a[0] - cx) * c + (a[1] - cy) * s, -(a[0] - cx) * s + (a[1] - cy) * c
        ub, vb = (b[0] - cx) * c + (b[1] - cy) * s, -(b[0] - cx) * s + (b[1] - cy) * c
        lo, hi = 0.0, 1.0
        inside = True
        for p0, d, h in ((ua, ub - ua, hx - 1e-6), (va, vb - va, hy - 1e-6)):
            if abs(d) < 1e-12:
                if abs(p0) >= h:
                    inside = False
                    break
                continue
            t0, t1 = (-h - p0) / d, (h - p0) / d
            if t0 > t1:
                t0, t1 = t1, t0
            lo, hi = max(lo, t0), min(hi, t1)
            if lo >= hi:
                inside = False
                break
        if inside:
            return True
    return False


def _exits(rects, pose: Sequence[float]) -> list[tuple[float, float]]:
    """Points outside every grown footprint that the base reaches from ``pose`` by sliding at its yaw:
    the nearest along each direction, the backward direction first. The pose itself when it is outside."""
    x, y, yaw = (float(v) for v in pose)
    if not _inside(rects, x, y):
        return [(x, y)]
    out = []
    for turn in EXIT_TURNS:
        ang = yaw + math.pi + math.radians(turn)
        ca, sa = math.cos(ang), math.sin(ang)
        for d in _EXIT_STEPS:
            px, py = x + d * ca, y + d * sa
            if not _inside(rects, px, py):
                out.append((px, py))
                break
    return out


def _corners(rects) -> list[tuple[float, float]]:
    pts = []
    for cx, cy, c, s, hx, hy in rects:
        for su, sv in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            u, v = su * (hx + 1e-3), sv * (hy + 1e-3)
            pt = (cx + u * c - v * s, cy + u * s + v * c)
            if not _inside(rects, *pt):
                pts.append(pt)
    return pts


def _contained(inner, outer) -> bool:
    """Whether grown rectangle ``inner`` lies inside ``outer`` (its corners do)."""
    cx, cy, c, s, hx, hy = inner
    corners = [(cx + u * c - v * s, cy + u * s + v * c) for u in (-hx, hx) for v in (-hy, hy)]
    return all(_inside([outer], x, y, slack=-1e-9) for x, y in corners)


class Roadmap:
    """The grown footprints of one scene and the visibility graph among their corners (built once; the
    start and goal join it per query)."""

    def __init__(self, footprints: Sequence[Footprint]):
        rects = _grown(footprints)
        # a footprint inside another's (a body on a counter) adds no corner the other does not block
        self.rects = [
            r
            for k, r in enumerate(rects)
            if not any(k != m and _contained(r, o) for m, o in enumerate(rects))
        ]
        self.corners = _corners(self.rects)
        n = len(self.corners)
        self.edges: list[list[tuple[int, float]]] = [[] for _ in range(n)]
        for i in range(n):
            for j in range(i + 1, n):
                if not _crosses(self.rects, self.corners[i], self.corners[j]):
                    d = math.dist(self.corners[i], self.corners[j])
                    self.edges[i].append((j, d))
                    self.edges[j].append((i, d))

    def shortest(self, a: tuple[float, float], b: tuple[float, float]) -> list[tuple[float, float]] | None:
        """The shortest path from a to b for a point among the rectangles (Dijkstra; nodes: a, b, corners)."""
        if not _crosses(self.rects, a, b):
            return [a, b]
        n = len(self.corners)
        nodes = [*self.corners, a, b]
        ia, ib = n, n + 1
        into_b = {j: math.dist(c, b) for j, c in enumerate(self.corners) if not _crosses(self.rects, c, b)}
        dist = {ia: 0.0}
        prev: dict[int, int] = {}
        heap = [(0.0, ia)]
        done: set[int] = set()
        while heap:
            d, i = heapq.heappop(heap)
            if i in done:
                continue
            done.add(i)
            if i == ib:
                break
            if i == ia:
                out = [
                    (j, math.dist(a, c)) for j, c in enumerate(self.corners) if not _crosses(self.rects, a, c)
                ]
            else:
                out = list(self.edges[i]) + ([(ib, into_b[i])] if i in into_b else [])
            for j, w in out:
                if j not in done and d + w < dist.get(j, math.inf):
                    dist[j] = d + w
                    prev[j] = i
                    heapq.heappush(heap, (d + w, j))
        if ib not in done:
            return None
        path, k = [nodes[ib]], ib
        while k != ia:
            k = prev[k]
            path.append(nodes[k])
        return path[::-1]


def around(roadmap: Roadmap, start: Sequence[float], goal: Sequence[float], tries: int = 3):
    """Base paths [x, y, yaw] from ``start`` to ``goal``, shortest first, lazily: slide out of the grown
    footprints at the start's yaw, follow the visibility graph turning on the way, slide in at the goal's
    yaw. Up to ``tries`` exits are tried at each end."""
    for sa in _exits(roadmap.rects, start)[:tries]:
        for ga in _exits(roadmap.rects, goal)[:tries]:
            mid = roadmap.shortest(sa, ga)
            if mid is None:
                continue
            length = sum(math.dist(p, q) for p, q in itertools.pairwise(mid))
            t1, t2 = float(start[2]), float(goal[2])
            path = [[float(start[0]), float(start[1]), t1]]
            done = 0.0
            for k, pt in enumerate(mid):
                if k:
                    done += math.dist(mid[k - 1], pt)
                f = done / length if length > 0 else 1.0
                path.append([pt[0], pt[1], t1 + (t2 - t1) * f])
            path.append([float(goal[0]), float(goal[1]), t2])
            yield _dedupe(path)


def _dedupe(path: list[list[float]]) -> list[list[float]]:
    out = [path[0]]
    for q in path[1:]:
        if max(abs(a - b) for a, b in zip(q, out[-1], strict=True)) > 1e-9:
            out.append(q)
    return out
