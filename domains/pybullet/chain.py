"""The robot's links as oriented boxes, placed by numpy forward kinematics for arrays of configurations.

The broad phase (domains/pybullet/broadphase.py) asks where every link is for a whole densified path at
once; one pybullet call per link and state would cost what it saves. The kinematics are read from pybullet
itself, so they are the model the full check uses: each joint's fixed transform from its parent's link
frame (``getLinkState`` at a reference configuration) and its axis (``getJointInfo``).

The boxes: Bullet collides a link's mesh as the convex hull of its vertices, grown by a small margin. Each
hull is cut into ``PIECES`` slabs along its longest axis and each slab bounded by a box in the link's frame
(the hull's vertices in the slab and the points where its edges cross the slab's faces), grown by the
margin Bullet adds: how much Bullet's own bound of the link (``getAABB``, with the robot posed so that the
link's frame is the world's) exceeds the hull's. A slab box is much tighter than one box per link (a
forearm is 30 cm long and 11 cm round). The build checks that the hulls and Bullet's bounds agree, and
tests/domains/pybullet/test_broadphase.py that the frames are pybullet's and that no probe touching a link
lies outside its boxes.

Frames are relative to pybullet's base frame (the root's inertial frame, which
``resetBasePositionAndOrientation`` sets): fixed for the Panda, ``[x, y, base_z]`` turned by ``yaw`` for the
mobile Panda.
"""

from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import pybullet as p
from scipy.spatial import ConvexHull

REVOLUTE, PRISMATIC = p.JOINT_REVOLUTE, p.JOINT_PRISMATIC
PIECES = 3  # slabs per link
AGREE = 1e-4  # metres: how closely the hull's bound and Bullet's must agree (else the model is not Bullet's)


def rotation(q) -> np.ndarray:
    """3 x 3 rotation matrix of a pybullet quaternion (x, y, z, w)."""
    return np.array(p.getMatrixFromQuaternion(list(q)), float).reshape(3, 3)


def transform(pos, quat) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation(quat)
    t[:3, 3] = pos
    return t


def _axis_rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations by ``angles`` about the unit ``axis`` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


@dataclass(frozen=True)
class Link:
    index: int  # pybullet link index (-1: the root)
    parent: int  # pybullet index of the parent link (-2 for the root)
    column: int | None  # the configuration entry that turns its joint (None: the joint stays as it is)
    axis: np.ndarray  # joint axis in this link's frame
    origin: np.ndarray  # 4 x 4: this link's frame in its parent's at the reference configuration
    reference: float  # the joint's value in the reference configuration


@dataclass(frozen=True)
class Piece:
    """A box in a link's frame that contains one slab of the link's collision shape."""

    link: int  # position in ``LinkChain.links``
    centre: np.ndarray
    half: np.ndarray


class LinkChain:
    """Forward kinematics of a world's robot: ``frames(confs)`` for (n, dof) arrays in the world's
    configuration layout (``[x, y, yaw, 7 arm joints]`` for the mobile Panda, 7 arm joints otherwise), and
    the links' boxes (``pieces``, ``link_boxes``). Joints outside the configuration (the open fingers) stay
    where they are when the chain is built."""

    def __init__(
        self, client: int, robot: int, urdf: str, arm_joints: list[int], mobile: bool, base_z: float
    ):
        self.mobile = mobile
        self.base_z = base_z
        offset = 3 if mobile else 0
        column = {j: offset + k for k, j in enumerate(arm_joints)}
        pos, quat = p.getBasePositionAndOrientation(robot, physicsClientId=client)
        self.base = transform(pos, quat)  # the fixed robot's base; the mobile one's comes with each conf
        inv_base = np.linalg.inv(self.base)
        n = p.getNumJoints(robot, physicsClientId=client)
        frames = {-1: np.eye(4)}
        names = {-1: p.getBodyInfo(robot, physicsClientId=client)[0].decode()}
        for j in range(n):
            s = p.getLinkState(robot, j, computeForwardKinematics=True, physicsClientId=client)
            frames[j] = inv_base @ transform(s[4], s[5])
            names[j] = p.getJointInfo(robot, j, physicsClientId=client)[12].decode()
        # the root's URDF frame in pybullet's base frame (the root's inertial frame)
        inertial = p.getDynamicsInfo(robot, -1, physicsClientId=client)[3:5]
        root_urdf = np.linalg.inv(transform(*inertial))
        shapes = _collision_shapes(urdf)
        links: list[Link] = []
        pieces: list[Piece] = []
        for j in range(-1, n):
            info = p.getJointInfo(robot, j, physicsClientId=client) if j >= 0 else None
            if info is not None and info[2] not in (REVOLUTE, PRISMATIC, p.JOINT_FIXED):
                raise ValueError(f"link {j}: joint type {info[2]} is not modelled")
            if info is not None and info[2] == REVOLUTE and j not in column:
                raise ValueError(f"link {j}: a revolute joint outside the configuration")
            moves = info is not None and info[2] == REVOLUTE
            parent = info[16] if info is not None else -2
            links.append(
                Link(
                    j,
                    parent,
                    column[j] if moves else None,
                    np.asarray(info[13] if info is not None else (0, 0, 1), float),
                    np.eye(4) if j < 0 else np.linalg.inv(frames[parent]) @ frames[j],
                    float(p.getJointState(robot, j, physicsClientId=client)[0]) if moves else 0.0,
                )
            )
            if not p.getCollisionShapeData(robot, j, physicsClientId=client):
                continue
            hull = shapes.get(names[j])
            if hull is None:
                raise ValueError(f"link {names[j]} collides in Bullet but the URDF gives it no geometry")
            if j < 0:
                hull = hull @ root_urdf[:3, :3].T + root_urdf[:3, 3]
            lo, hi = _local_bound(client, robot, j, self.base @ frames[j])
            pieces += _pieces(len(links) - 1, hull, lo, hi, names[j])
        p.resetBasePositionAndOrientation(robot, pos, quat, physicsClientId=client)
        self.links = links
        self.pieces = pieces
        self._memo: dict[Any, Any] = {}
        self.order = {link.index: k for k, link in enumerate(links)}
        # one box per link with geometry: the bound of its pieces (the broad phase's first, coarse test)
        self.geometric = sorted({pc.link for pc in pieces})
        self.link_boxes: list[tuple[np.ndarray, np.ndarray]] = []
        for k in self.geometric:
            lo = np.min([pc.centre - pc.half for pc in pieces if pc.link == k], axis=0)
            hi = np.max([pc.centre + pc.half for pc in pieces if pc.link == k], axis=0)
            self.link_boxes.append(((lo + hi) / 2, (hi - lo) / 2))

    def memo(self, key: Any, build: Callable[[], Any]) -> Any:
        """What ``build`` makes for ``key``, made once per chain (the broad phase's robot-side tables)."""
        if key not in self._memo:
            self._memo[key] = build()
        return self._memo[key]

    def base_frames(self, confs: np.ndarray) -> np.ndarray:
        """(n, 4, 4) pybullet base frames."""
        n = len(confs)
        if not self.mobile:
            return np.broadcast_to(self.base, (n, 4, 4)).copy()
        out = np.zeros((n, 4, 4))
        c, s = np.cos(confs[:, 2]), np.sin(confs[:, 2])
        out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
        out[:, 2, 2] = out[:, 3, 3] = 1.0
        out[:, 0, 3], out[:, 1, 3], out[:, 2, 3] = confs[:, 0], confs[:, 1], self.base_z
        return out

    def frames(self, confs) -> np.ndarray:
        """(n, links, 4, 4) world frames of every link (the order of ``self.links``) for (n, dof) confs."""
        confs = np.atleast_2d(np.asarray(confs, float))
        n = len(confs)
        out = np.empty((n, len(self.links), 4, 4))
        for k, link in enumerate(self.links):
            if link.index < 0:
                out[:, k] = self.base_frames(confs)
                continue
            frame = out[:, self.order[link.parent]] @ link.origin
            if link.column is not None:
                angle = confs[:, link.column] - link.reference
                if abs(abs(link.axis[2]) - 1.0) < 1e-12:  # about the link's z axis (the Panda's): turn x, y
                    c, s = np.cos(angle)[:, None], np.sin(angle * link.axis[2])[:, None]
                    x, y = frame[:, :3, 0].copy(), frame[:, :3, 1].copy()
                    frame[:, :3, 0] = c * x + s * y
                    frame[:, :3, 1] = c * y - s * x
                else:
                    turn = np.zeros((n, 4, 4))
                    turn[:, :3, :3] = _axis_rotations(link.axis, angle)
                    turn[:, 3, 3] = 1.0
                    frame = frame @ turn
            out[:, k] = frame
        return out


def _local_bound(client: int, robot: int, link: int, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bullet's bound of ``link``'s collision shape in the link's own frame (``frame``: its world frame now):
    the robot posed so that the link's frame is the world frame, and the link's AABB."""
    pos, quat = p.getBasePositionAndOrientation(robot, physicsClientId=client)
    moved = np.linalg.inv(frame) @ transform(pos, quat)  # the base that lands the link's frame on the world's
    p.resetBasePositionAndOrientation(
        robot, moved[:3, 3].tolist(), _quat(moved[:3, :3]), physicsClientId=client
    )
    lo, hi = (np.asarray(v, float) for v in p.getAABB(robot, link, physicsClientId=client))
    p.resetBasePositionAndOrientation(robot, pos, quat, physicsClientId=client)
    return lo, hi


def _pieces(link: int, points: np.ndarray, lo: np.ndarray, hi: np.ndarray, name: str) -> list[Piece]:
    """PIECES boxes covering the convex hull of ``points`` (a link's frame), grown by Bullet's margin."""
    hull = ConvexHull(points)
    verts = points[hull.vertices]
    tri = hull.simplices
    edges = np.unique(
        np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]]), axis=1), axis=0
    )
    vlo, vhi = verts.min(axis=0), verts.max(axis=0)
    grow = (hi - lo) / 2 - (vhi - vlo) / 2
    if np.any(np.abs((hi + lo) / 2 - (vhi + vlo) / 2) > AGREE) or np.any(grow < -AGREE):
        raise ValueError(f"link {name}: the URDF's collision hull and Bullet's bound of it disagree")
    margin = float(max(0.0, grow.max())) + AGREE
    if hull.volume >= 0.99 * float(np.prod(vhi - vlo)):  # a box already (the mobile platform): one piece
        return [Piece(link, (vlo + vhi) / 2, (vhi - vlo) / 2 + margin)]
    axis = int(np.argmax(vhi - vlo))
    cuts = np.linspace(vlo[axis], vhi[axis], PIECES + 1)
    a, b = points[edges[:, 0]], points[edges[:, 1]]
    out = []
    for s0, s1 in itertools.pairwise(cuts):
        inside = [verts[(verts[:, axis] >= s0) & (verts[:, axis] <= s1)]]
        for cut in (s0, s1):  # where the hull's edges cross the slab's faces
            da, db = a[:, axis] - cut, b[:, axis] - cut
            crossing = (da * db <= 0) & (da != db)
            t = (da[crossing] / (da[crossing] - db[crossing]))[:, None]
            inside.append(a[crossing] + t * (b[crossing] - a[crossing]))
        pts = np.concatenate(inside)
        plo, phi = pts.min(axis=0), pts.max(axis=0)
        out.append(Piece(link, (plo + phi) / 2, (phi - plo) / 2 + margin))
    return out


@cache
def _obj_vertices(path: str) -> np.ndarray:
    with open(path) as f:
        return np.array([[float(v) for v in line.split()[1:4]] for line in f if line.startswith("v ")])


def _collision_shapes(urdf: str) -> dict[str, np.ndarray]:
    """Per link name, the points whose convex hull is its collision geometry, in the URDF link frame."""
    out: dict[str, np.ndarray] = {}
    for link in ET.parse(urdf).getroot().iter("link"):
        points = []
        for col in link.iter("collision"):
            origin = col.find("origin")
            xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
            rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
            geometry = col.find("geometry")
            mesh = geometry.find("mesh") if geometry is not None else None
            box = geometry.find("box") if geometry is not None else None
            if mesh is not None:
                scale = [float(v) for v in mesh.get("scale", "1 1 1").split()]
                v = _obj_vertices(mesh.get("filename", "")) * scale
            elif box is not None:
                size = np.array([float(x) for x in box.get("size", "0 0 0").split()])
                corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
                v = corners * size / 2
            else:
                raise ValueError(f"link {link.get('name')}: only mesh and box collision geometry is modelled")
            r = rotation(p.getQuaternionFromEuler(rpy))
            points.append(v @ r.T + np.array(xyz))
        if points:
            out[str(link.get("name"))] = np.concatenate(points)
    return out


def _quat(r: np.ndarray) -> list[float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method, the branch on the largest diagonal term)."""
    t = float(np.trace(r))
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = s / 4
        v[j] = (r[j, i] + r[i, j]) / s
        v[k] = (r[k, i] + r[i, k]) / s
        q = [*v, (r[k, j] - r[j, k]) / s]
    return [float(x) for x in q]
