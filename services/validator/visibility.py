"""Visibility from the scene's fixed camera, by the validator's own ray casting (slab test for boxes,
quadratic for cylinders): a body is seen at a pose when it is inside the camera's field of view and a ray
from the camera to its top centre or its centre meets it before any other solid. The robot is left out:
it occludes only while it moves, and the detection certifies the pose against the world."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from services.validator import spatial
from services.validator.plan import CameraInfo
from services.validator.world import Solid


def ray_entry(origin: np.ndarray, direction: np.ndarray, solid: Solid) -> float | None:
    """Distance along the unit ``direction`` where the ray enters ``solid`` (None if it misses)."""
    inv = spatial.invert(solid.pose)
    o = inv[:3, :3] @ origin + inv[:3, 3]
    d = inv[:3, :3] @ direction
    h = np.asarray(solid.size, float) / 2
    t_lo, t_hi = 0.0, np.inf
    axes = (2,) if solid.shape == "cylinder" else (0, 1, 2)
    for a in axes:
        if abs(d[a]) < 1e-12:
            if abs(o[a]) > h[a]:
                return None
            continue
        t1, t2 = sorted(((-h[a] - o[a]) / d[a], (h[a] - o[a]) / d[a]))
        t_lo, t_hi = max(t_lo, t1), min(t_hi, t2)
    if solid.shape == "cylinder":  # the side: x^2 + y^2 <= r^2
        r = h[0]
        qa = d[0] ** 2 + d[1] ** 2
        qb = 2 * (o[0] * d[0] + o[1] * d[1])
        qc = o[0] ** 2 + o[1] ** 2 - r * r
        if qa < 1e-12:
            if qc > 0:
                return None
        else:
            disc = qb * qb - 4 * qa * qc
            if disc < 0:
                return None
            s = np.sqrt(disc)
            t_lo, t_hi = max(t_lo, (-qb - s) / (2 * qa)), min(t_hi, (-qb + s) / (2 * qa))
    return float(t_lo) if t_lo <= t_hi else None


def in_view(camera: CameraInfo, point: Sequence[float] | np.ndarray) -> bool:
    axis = np.asarray(camera.target, float) - np.asarray(camera.position, float)
    to = np.asarray(point, float) - np.asarray(camera.position, float)
    cos = float(axis @ to) / (np.linalg.norm(axis) * np.linalg.norm(to) + 1e-12)
    return bool(cos >= np.cos(np.radians(camera.fov_deg / 2)))


def visible(camera: CameraInfo, body: Solid, others: Sequence[Solid]) -> tuple[bool, str]:
    """(seen, why not): ``body`` at its current pose against ``others`` (surfaces and other bodies)."""
    centre = body.pose[:3, 3]
    top = centre + body.pose[:3, 2] * (body.size[2] / 2 - 1e-3)
    origin = np.asarray(camera.position, float)
    why = ""
    for point in (top, centre):
        if not in_view(camera, point):
            why = f"{body.name} is outside the field of view of {camera.name}"
            continue
        direction = point - origin
        direction = direction / np.linalg.norm(direction)
        own = ray_entry(origin, direction, body)
        if own is None:
            why = f"the ray from {camera.name} misses {body.name}"
            continue
        blockers = [
            (t, o.name) for o in others if (t := ray_entry(origin, direction, o)) is not None and t < own
        ]
        if not blockers:
            return True, ""
        why = f"{min(blockers)[1]} hides {body.name} from {camera.name}"
    return False, why
