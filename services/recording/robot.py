"""The robot as the recording draws it: link meshes from the visual URDF and forward kinematics.

Forward kinematics runs in a private pybullet ``DIRECT`` client with the Panda of ``pybullet_data``
(visual URDF; the stripped copy the workers use has no meshes). Configurations follow the worlds'
convention: 7 arm joints for ``panda``; ``[x, y, yaw, 7 arm joints]`` for ``mobile_panda``, whose arm
stands on a box platform (``PLATFORM``, the same numbers as ``worker/robots.py``) that the base pose moves.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PLATFORM = (0.5, 0.4, 0.3)  # mobile base box: length, width, height (matches worker/robots.py)
FINGER_OPEN = 0.04
GRASP_LINK_NAME = "panda_grasptarget"
ARM_JOINTS = 7
ROBOT_KINDS = ("panda", "mobile_panda")


def panda_urdf() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


@dataclass(frozen=True)
class Visual:
    mesh: str  # absolute path of the OBJ file
    xyz: tuple[float, float, float]
    quat: tuple[float, float, float, float]  # x, y, z, w
    scale: tuple[float, float, float]


def rpy_quat(r: float, p: float, y: float) -> tuple[float, float, float, float]:
    cr, sr, cp, sp, cy, sy = math.cos(r / 2), math.sin(r / 2), math.cos(p / 2), math.sin(p / 2), math.cos(y / 2), math.sin(y / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def link_visuals(urdf: Path) -> dict[str, list[Visual]]:
    """Link name -> mesh visuals (``package://`` paths resolved against the URDF's folder)."""
    root = ET.parse(urdf).getroot()
    out: dict[str, list[Visual]] = {}
    for link in root.findall("link"):
        visuals = []
        for v in link.findall("visual"):
            mesh = v.find("geometry/mesh")
            if mesh is None or not mesh.get("filename"):
                continue
            name = mesh.get("filename", "").removeprefix("package://")
            path = name if os.path.isabs(name) else str(urdf.parent / name)
            origin = v.find("origin")
            xyz = tuple(float(x) for x in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split())
            rpy = tuple(float(x) for x in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split())
            scale = tuple(float(x) for x in mesh.get("scale", "1 1 1").split())
            visuals.append(Visual(path, xyz, rpy_quat(*rpy), scale))  # type: ignore[arg-type]
        if visuals:
            out[link.get("name", "")] = visuals
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of xyzw quaternions (broadcasts over leading axes)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack(
        [aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
         aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz],
        axis=-1,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by xyzw quaternions ``q`` (broadcasts)."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


class Kinematics:
    """Link poses of a robot configuration, in the world frame.

    >>> kin = Kinematics("panda", base=(0, 0, 0, 0))
    >>> names, pos, quat = kin.link_poses([0, -0.6, 0, -2.2, 0, 1.6, 0.785])
    >>> names[0], pos.shape
    ('panda_link0', (12, 3))

    Call :meth:`close` (or use it as a context manager) to free the pybullet client.
    """

    def __init__(self, kind: str, base: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        import pybullet as p

        if kind not in ROBOT_KINDS:
            raise ValueError(f"unknown robot {kind!r}; use one of {', '.join(ROBOT_KINDS)}")
        self._p = p
        self.kind = kind
        self.mobile = kind == "mobile_panda"
        self.base = tuple(float(v) for v in base)
        self.urdf = panda_urdf()
        self.cid = p.connect(p.DIRECT)
        self.robot = p.loadURDF(str(self.urdf), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True, physicsClientId=self.cid)
        n = p.getNumJoints(self.robot, physicsClientId=self.cid)
        info = [p.getJointInfo(self.robot, j, physicsClientId=self.cid) for j in range(n)]
        self.link_names = [p.getBodyInfo(self.robot, physicsClientId=self.cid)[0].decode()] + [i[12].decode() for i in info]
        movable = [j for j in range(n) if info[j][2] != p.JOINT_FIXED]
        self.arm = movable[:ARM_JOINTS]
        self.fingers = movable[ARM_JOINTS:]
        for f in self.fingers:
            p.resetJointState(self.robot, f, FINGER_OPEN, physicsClientId=self.cid)
        self.grasp_index = self.link_names.index(GRASP_LINK_NAME) if GRASP_LINK_NAME in self.link_names else len(self.link_names) - 1
        self.dof = ARM_JOINTS + (3 if self.mobile else 0)

    def __enter__(self) -> Kinematics:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.cid is not None and self._p.isConnected(self.cid):
            self._p.disconnect(self.cid)
        self.cid = None

    def arm_base(self, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World pose of ``panda_link0``: the fixed base, or the platform's top for the mobile Panda."""
        bx, by, bz, byaw = self.base
        if not self.mobile:
            return np.array([bx, by, bz]), yaw_quat(byaw)
        return np.array([conf[0], conf[1], bz + PLATFORM[2]]), yaw_quat(conf[2])

    def platform_pose(self, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.array([conf[0], conf[1], self.base[2] + PLATFORM[2] / 2]), yaw_quat(conf[2])

    def link_poses(self, conf: list[float] | np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray]:
        """(link names, positions (n, 3), quaternions xyzw (n, 4)) of every link frame (URDF frames)."""
        p = self._p
        q = np.asarray(conf, float)
        if len(q) != self.dof:
            raise ValueError(f"{self.kind} configurations have {self.dof} values, got {len(q)}")
        for j, v in zip(self.arm, q[-ARM_JOINTS:], strict=True):
            p.resetJointState(self.robot, j, float(v), physicsClientId=self.cid)
        states = p.getLinkStates(
            self.robot, list(range(len(self.link_names) - 1)), computeForwardKinematics=True, physicsClientId=self.cid
        )
        # the pybullet base stays where it was loaded (link0's URDF frame at the origin): resetting the base
        # would place its inertial frame, not its link frame. Compose with the real base pose here instead.
        local_pos = np.array([[0.0, 0.0, 0.0]] + [s[4] for s in states])
        local_quat = np.array([[0.0, 0.0, 0.0, 1.0]] + [s[5] for s in states])
        pos, orn = self.arm_base(q)
        positions = pos + quat_rotate(orn, local_pos)
        quats = quat_mul(orn, local_quat)
        return self.link_names, positions, quats
