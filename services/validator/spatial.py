"""Rigid transforms as 4x4 numpy matrices (single or batched ``(..., 4, 4)``); quaternions ``[x, y, z, w]``.

The validator's own pose math: nothing here is shared with the planner's geometry.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Matrix = np.ndarray


def rotation_rpy(roll: float, pitch: float, yaw: float) -> Matrix:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rotation_quat(q: Sequence[float]) -> Matrix:
    x, y, z, w = (float(v) for v in q)
    n = x * x + y * y + z * z + w * w
    if n < 1e-12:
        raise ValueError(f"quaternion {list(q)} has zero length")
    s = 2.0 / n
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


def transform(rotation: Matrix | None = None, translation: Sequence[float] = (0.0, 0.0, 0.0)) -> Matrix:
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


def from_xyz_rpy(xyz: Sequence[float], rpy: Sequence[float]) -> Matrix:
    return transform(rotation_rpy(*rpy), xyz)


def from_pose4(pose: Sequence[float], z_offset: float = 0.0) -> Matrix:
    """An upright pose ``[x, y, z, yaw]``."""
    return transform(rotation_rpy(0.0, 0.0, float(pose[3])), (pose[0], pose[1], pose[2] + z_offset))


def from_pos_quat(values: Sequence[float]) -> Matrix:
    """``[x, y, z, qx, qy, qz, qw]``."""
    return transform(rotation_quat(values[3:7]), values[:3])


def invert(t: Matrix) -> Matrix:
    """Inverse of a rigid transform (batched)."""
    out = np.zeros_like(t)
    r = t[..., :3, :3]
    rt = np.swapaxes(r, -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def axis_rotation(axis: Sequence[float], angles: np.ndarray) -> np.ndarray:
    """Rotations by ``angles`` (shape (N,)) about the unit ``axis``: (N, 4, 4) (Rodrigues)."""
    k = np.asarray(axis, float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    c, s = np.cos(angles)[:, None, None], np.sin(angles)[:, None, None]
    out = np.tile(np.eye(4), (len(angles), 1, 1))
    out[:, :3, :3] = np.eye(3) + s * kx + (1 - c) * (kx @ kx)
    return out


def axis_translation(axis: Sequence[float], amounts: np.ndarray) -> np.ndarray:
    out = np.tile(np.eye(4), (len(amounts), 1, 1))
    out[:, :3, 3] = np.asarray(axis, float)[None, :] * np.asarray(amounts, float)[:, None]
    return out


def rotation_angle(a: Matrix, b: Matrix) -> float:
    """Angle (rad) of the rotation between the rotation parts of ``a`` and ``b``."""
    r = a[:3, :3].T @ b[:3, :3]
    return float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))


def yaw_of(t: Matrix) -> float:
    return float(np.arctan2(t[1, 0], t[0, 0]))


def tilt_of(t: Matrix) -> float:
    """Angle (rad) between the frame's z axis and the world's z axis."""
    return float(np.arccos(np.clip(t[2, 2], -1.0, 1.0)))


def wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)
