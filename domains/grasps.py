"""Grasps as data: the grasp frame (between the fingertips, z out of the hand) in the body frame, for each
approach direction, and the hand and body poses they relate (pure Python, no pybullet)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from domains.poses import Pose, Quat, Vec3, compose, invert, pose_quat

# Approach direction (unit vector in the body frame along which the hand moves in) -> hand z axis.
GRASP_DIRECTIONS = ("top", "front", "back", "left", "right")
GRASP_DEPTH = 0.025  # how far the fingertips reach past the top face (top grasps)


def _quat_from_axes(xa: Vec3, ya: Vec3, za: Vec3) -> Quat:
    m = ((xa[0], ya[0], za[0]), (xa[1], ya[1], za[1]), (xa[2], ya[2], za[2]))
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        return ((m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s)
    if m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        return (0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s)
    if m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        return ((m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s)
    s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
    return ((m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s, (m[1][0] - m[0][1]) / s)


def grasp(size: Vec3, direction: str, spin: int = 0) -> dict[str, Any]:
    """A grasp as JSON: the grasp frame (between the fingertips, z out of the hand) in the body frame.

    ``top``: hand z points down, fingertips ``GRASP_DEPTH`` below the top face; ``spin`` 0/1 turns the
    fingers' closing axis from the body's y to its x axis. Side grasps close at mid height: ``front``
    approaches along +x (from the body's -x side), ``back`` along -x, ``left`` along -y, ``right`` along +y.
    """
    h = size[2] / 2
    if direction == "top":
        za: Vec3 = (0.0, 0.0, -1.0)
        ya: Vec3 = (0.0, 1.0, 0.0) if spin == 0 else (1.0, 0.0, 0.0)
        pos: Vec3 = (0.0, 0.0, h - GRASP_DEPTH)
    else:
        za = {
            "front": (1.0, 0.0, 0.0),
            "back": (-1.0, 0.0, 0.0),
            "left": (0.0, -1.0, 0.0),
            "right": (0.0, 1.0, 0.0),
        }[direction]
        ya = (0.0, 0.0, 1.0) if spin == 1 else ((0.0, 1.0, 0.0) if za[0] else (1.0, 0.0, 0.0))
        depth = min(GRASP_DEPTH, (size[0] if za[0] else size[1]) / 2)
        half = size[0] / 2 if za[0] else size[1] / 2
        pos = (-za[0] * (half - depth), -za[1] * (half - depth), 0.0)
    xa = (ya[1] * za[2] - ya[2] * za[1], ya[2] * za[0] - ya[0] * za[2], ya[0] * za[1] - ya[1] * za[0])
    q = _quat_from_axes(xa, ya, za)
    name = direction if spin == 0 else f"{direction}{spin}"
    return {"name": name, "tf": [round(v, 9) for v in (*pos, *q)]}


def grasp_tf(g: dict[str, Any]) -> Pose:
    t = g["tf"]
    return (t[0], t[1], t[2]), (t[3], t[4], t[5], t[6])


def hand_pose(body_pose: Sequence[float], g: dict[str, Any]) -> Pose:
    """World pose of the grasp frame when body (at ``body_pose``) is held with grasp ``g``."""
    return compose(pose_quat(body_pose), grasp_tf(g))


def body_pose_from_hand(hand: Pose, g: dict[str, Any]) -> Pose:
    return compose(hand, invert(grasp_tf(g)))
