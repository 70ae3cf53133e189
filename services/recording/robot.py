"""The robot as the recording draws it: link meshes from the visual URDF and forward kinematics.

The Panda is the one of ``pybullet_data`` (visual URDF); the forward kinematics are computed in numpy
from its joints, checked against the workers' pybullet world in the tests. Configurations follow the worlds'
convention: 7 arm joints for ``panda``; ``[x, y, yaw, 7 arm joints]`` for ``mobile_panda``, whose arm
stands on a box platform (``domains.panda.PLATFORM``, as in the workers' worlds) that the base pose moves.
"""

from __future__ import annotations

import math
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from domains.panda import ARM_JOINTS, FINGER_OPEN, PLATFORM, ROBOT_KINDS

GRASP_LINK_NAME = "panda_grasptarget"


def panda_urdf() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


def cache_dir() -> Path:
    path = Path(os.environ.get("ETAMP_CACHE", Path(tempfile.gettempdir()) / "etamp-cache")) / "recording"
    path.mkdir(parents=True, exist_ok=True)
    return path


@dataclass(frozen=True)
class Visual:
    mesh: str  # absolute path of the OBJ file
    xyz: tuple[float, float, float]
    quat: tuple[float, float, float, float]  # x, y, z, w
    scale: tuple[float, float, float]


def rpy_quat(r: float, p: float, y: float) -> tuple[float, float, float, float]:
    cr, sr, cp, sp, cy, sy = (
        math.cos(r / 2),
        math.sin(r / 2),
        math.cos(p / 2),
        math.sin(p / 2),
        math.cos(y / 2),
        math.sin(y / 2),
    )
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def _triple(text: str) -> tuple[float, float, float]:
    """A URDF attribute of three numbers ("0 0.1 0")."""
    x, y, z = (float(v) for v in text.split())
    return x, y, z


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
            xyz = _triple(origin.get("xyz", "0 0 0") if origin is not None else "0 0 0")
            rpy = _triple(origin.get("rpy", "0 0 0") if origin is not None else "0 0 0")
            scale = _triple(mesh.get("scale", "1 1 1"))
            visuals.append(Visual(path, xyz, rpy_quat(*rpy), scale))
        if visuals:
            out[link.get("name", "")] = visuals
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of xyzw quaternions (broadcasts over leading axes)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by xyzw quaternions ``q`` (broadcasts)."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * _cross(u, v)
    out: np.ndarray = v + w * t + _cross(u, t)
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross without its axis bookkeeping (which costs more than the product for small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # revolute | continuous | prismatic | fixed
    parent: str
    child: str
    xyz: np.ndarray
    quat: np.ndarray  # origin rotation, xyzw
    axis: np.ndarray


def _joint_link(joint: ET.Element, tag: str) -> str:
    """The link a URDF joint's ``<parent>`` or ``<child>`` names."""
    element = joint.find(tag)
    link = element.get("link") if element is not None else None
    if link is None:
        raise ValueError(f"URDF joint {joint.get('name')!r} names no {tag} link")
    return link


@lru_cache(maxsize=8)
def urdf_joints(urdf: Path) -> tuple[str, tuple[Joint, ...]]:
    """(root link, joints in file order) of a URDF: the file order of the Panda is parent-first."""
    root = ET.parse(urdf).getroot()
    joints = []
    for j in root.findall("joint"):
        origin = j.find("origin")
        axis = j.find("axis")
        xyz = [float(x) for x in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
        rpy = [float(x) for x in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
        ax = np.array([float(x) for x in (axis.get("xyz", "1 0 0") if axis is not None else "1 0 0").split()])
        joints.append(
            Joint(
                j.get("name", ""),
                j.get("type", "fixed"),
                _joint_link(j, "parent"),
                _joint_link(j, "child"),
                np.array(xyz),
                np.array(rpy_quat(*rpy)),
                ax / (np.linalg.norm(ax) or 1.0),
            )
        )
    children = {j.child for j in joints}
    roots = [link.get("name", "") for link in root.findall("link") if link.get("name") not in children]
    return roots[0], tuple(joints)


class Kinematics:
    """Link poses of robot configurations in the world frame: batched forward kinematics in numpy from the
    URDF's joint origins and axes (a plan's thousands of frames in milliseconds; pybullet would need a
    call per frame). The fingers stay open (``FINGER_OPEN``), as in the workers' kinematic grasps.

    >>> kin = Kinematics("panda", base=(0, 0, 0, 0))
    >>> names, pos, quat = kin.link_poses([0, -0.6, 0, -2.2, 0, 1.6, 0.785])
    >>> names[0], pos.shape
    ('panda_link0', (13, 3))
    """

    def __init__(self, kind: str, base: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        if kind not in ROBOT_KINDS:
            raise ValueError(f"unknown robot {kind!r}; use one of {', '.join(ROBOT_KINDS)}")
        self.kind = kind
        self.mobile = kind == "mobile_panda"
        self.base = tuple(float(v) for v in base)
        self.urdf = panda_urdf()
        root, self.joints = urdf_joints(self.urdf)
        self.link_names = [root] + [j.child for j in self.joints]
        movable = [i for i, j in enumerate(self.joints) if j.kind != "fixed"]
        self.arm = movable[:ARM_JOINTS]
        self.fingers = movable[ARM_JOINTS:]
        self.grasp_index = (
            self.link_names.index(GRASP_LINK_NAME)
            if GRASP_LINK_NAME in self.link_names
            else len(self.link_names) - 1
        )
        self.dof = ARM_JOINTS + (3 if self.mobile else 0)

    # kept for callers that used the pybullet version as a context manager
    def __enter__(self) -> Kinematics:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        pass

    def arm_base(self, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World pose of ``panda_link0`` for one configuration (see :meth:`arm_bases`)."""
        pos, quat = self.arm_bases(np.asarray(conf, float)[None])
        return pos[0], quat[0]

    def arm_bases(self, confs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World poses of ``panda_link0``: the fixed base, or the platform's top for the mobile Panda."""
        bx, by, bz, byaw = self.base
        n = len(confs)
        if not self.mobile:
            return np.tile([bx, by, bz], (n, 1)).astype(float), np.tile(yaw_quat(byaw), (n, 1))
        pos = np.column_stack([confs[:, 0], confs[:, 1], np.full(n, bz + PLATFORM[2])])
        half = confs[:, 2] / 2
        quat = np.column_stack([np.zeros(n), np.zeros(n), np.sin(half), np.cos(half)])
        return pos, quat

    def platform_pose(self, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.array([conf[0], conf[1], self.base[2] + PLATFORM[2] / 2]), yaw_quat(conf[2])

    def link_poses(self, conf: list[float] | np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray]:
        """(link names, positions (n, 3), quaternions xyzw (n, 4)) of every link frame (URDF frames)."""
        names, pos, quat = self.link_poses_batch(np.asarray(conf, float)[None])
        return names, pos[0], quat[0]

    def link_poses_batch(self, confs: np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Link frames of ``F`` configurations at once: positions (F, n, 3), quaternions (F, n, 4)."""
        confs = np.asarray(confs, float)
        if confs.ndim != 2 or confs.shape[1] != self.dof:
            raise ValueError(f"{self.kind} configurations have {self.dof} values, got shape {confs.shape}")
        f = len(confs)
        values = np.zeros((f, len(self.joints)))
        values[:, self.arm] = confs[:, -ARM_JOINTS:]
        values[:, self.fingers] = FINGER_OPEN
        index = {name: i for i, name in enumerate(self.link_names)}
        pos = np.empty((f, len(self.link_names), 3))
        quat = np.empty((f, len(self.link_names), 4))
        pos[:, 0], quat[:, 0] = self.arm_bases(confs)
        for k, j in enumerate(self.joints):
            pp, pq = pos[:, index[j.parent]], quat[:, index[j.parent]]
            p = pp + quat_rotate(pq, j.xyz)
            q = quat_mul(pq, j.quat)
            if j.kind in ("revolute", "continuous"):
                half = values[:, k, None] / 2
                q = quat_mul(q, np.concatenate([j.axis * np.sin(half), np.cos(half)], axis=1))
            elif j.kind == "prismatic":
                p = p + quat_rotate(q, j.axis * values[:, k, None])
            pos[:, k + 1], quat[:, k + 1] = p, q
        return self.link_names, pos, quat
