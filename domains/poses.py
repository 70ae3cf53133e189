"""Pure-Python pose math, which the scene checks and the domain models use without pybullet: planar
footprints and overlaps of upright yawed boxes, quaternions ``[x, y, z, w]`` (pybullet's order) and poses
as ``(position, quaternion)`` pairs. Scene poses are ``[x, y, z, yaw]``."""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # x, y, z, w
Pose4 = tuple[float, float, float, float]  # x, y, z, yaw
Pose = tuple[Vec3, Quat]  # position, orientation
TOUCH_TOL = 2e-3  # how far a body may float above / sink into its support and still count as resting


def footprint(size: Vec3, yaw: float) -> tuple[float, float]:
    """Half extents in x, y of the axis-aligned box around a yawed footprint."""
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return (c * size[0] + s * size[1]) / 2, (s * size[0] + c * size[1]) / 2


def aabb(size: Vec3, pose: Pose4) -> tuple[Vec3, Vec3]:
    hx, hy = footprint(size, pose[3])
    hz = size[2] / 2
    return (pose[0] - hx, pose[1] - hy, pose[2] - hz), (pose[0] + hx, pose[1] + hy, pose[2] + hz)


def _corners(size: Vec3, pose: Sequence[float]) -> list[tuple[float, float]]:
    c, s = math.cos(pose[3]), math.sin(pose[3])
    hx, hy = size[0] / 2, size[1] / 2
    return [
        (pose[0] + c * x - s * y, pose[1] + s * x + c * y)
        for x, y in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))
    ]


def boxes_overlap(
    sa: Vec3, pa: Sequence[float], sb: Vec3, pb: Sequence[float], tol: float = TOUCH_TOL
) -> bool:
    """Whether two upright yawed boxes overlap by more than ``tol`` (separating axes in the plane, then z)."""
    if pa[2] - sa[2] / 2 >= pb[2] + sb[2] / 2 - tol or pb[2] - sb[2] / 2 >= pa[2] + sa[2] / 2 - tol:
        return False
    ca, cb = _corners(sa, pa), _corners(sb, pb)
    for yaw in (pa[3], pb[3]):
        for ax in ((math.cos(yaw), math.sin(yaw)), (-math.sin(yaw), math.cos(yaw))):
            a = [x * ax[0] + y * ax[1] for x, y in ca]
            b = [x * ax[0] + y * ax[1] for x, y in cb]
            if max(a) <= min(b) + tol or max(b) <= min(a) + tol:
                return False
    return True


def quat_mul(a: Sequence[float], b: Sequence[float]) -> Quat:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def quat_rotate(q: Sequence[float], v: Sequence[float]) -> Vec3:
    x, y, z, _w = quat_mul(quat_mul(q, (v[0], v[1], v[2], 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return (x, y, z)


def yaw_quat(yaw: float) -> Quat:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def pose_quat(pose: Sequence[float]) -> Pose:
    return (pose[0], pose[1], pose[2]), yaw_quat(pose[3])


def compose(a: Pose, b: Pose) -> Pose:
    """(pos, quat) a * b."""
    pa, qa = a
    pb, qb = b
    r = quat_rotate(qa, pb)
    return (pa[0] + r[0], pa[1] + r[1], pa[2] + r[2]), quat_mul(qa, qb)


def invert(a: Pose) -> Pose:
    p, q = a
    qi = (-q[0], -q[1], -q[2], q[3])
    r = quat_rotate(qi, p)
    return (-r[0], -r[1], -r[2]), qi


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
