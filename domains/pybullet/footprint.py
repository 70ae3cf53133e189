"""Exact overlap of upright boxes (yaw only): the mobile base's platform against the fixed surfaces.

Bullet under-reports how deep a yawed box's corner is in another box: at a cook-7 base configuration the
exact depth is 1.34 mm where ``getContactPoints`` gives 0.05 mm and ``getClosestPoints`` 0.99 mm, so a base
path grazing a counter passed the planner and failed the validator. Upright boxes are cheap to test
exactly: the separating axis theorem over the two footprints' edge normals, and the z intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class UprightBox:
    """A box standing upright: centre (x, y), yaw, half extents (hx, hy), z from ``z0`` to ``z1``."""

    x: float
    y: float
    yaw: float
    hx: float
    hy: float
    z0: float
    z1: float


def _radius(box: UprightBox, ax: float, ay: float) -> float:
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    return box.hx * abs(ax * c + ay * s) + box.hy * abs(-ax * s + ay * c)


def penetration(a: UprightBox, b: UprightBox) -> float:
    """How deep ``a`` and ``b`` overlap (metres; <= 0: apart or touching): the smallest overlap over the
    separating axes, which for two boxes is the exact penetration depth."""
    depth = min(a.z1, b.z1) - max(a.z0, b.z0)
    dx, dy = b.x - a.x, b.y - a.y
    if depth <= 0 or math.hypot(dx, dy) >= math.hypot(a.hx, a.hy) + math.hypot(b.hx, b.hy):
        return min(depth, 0.0)  # apart in z, or the circumscribed circles are: the common case, cheap
    for yaw in (a.yaw, a.yaw + math.pi / 2, b.yaw, b.yaw + math.pi / 2):
        ax, ay = math.cos(yaw), math.sin(yaw)
        depth = min(depth, _radius(a, ax, ay) + _radius(b, ax, ay) - abs(dx * ax + dy * ay))
        if depth <= 0:
            return depth
    return depth
