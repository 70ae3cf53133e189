"""Lower bounds on the distance between two links of the arm whose relative pose turns on one or two
joints, from a table of Bullet's own distances.

Boxes cannot tell the forearm (panda_link5) from the wrist and hand (panda_link7, panda_hand): they are
about 2 cm apart in most postures, less than the boxes' slack, and the pair can collide (the validator's
mutation table folds the wrist into the forearm). But their relative pose depends on joints 6 and 7 only.
:class:`PairTable` keeps Bullet's distance between the two links (``getClosestPoints``, the shapes the full
check collides) at the nodes of a grid over those joints, filled when first needed, and bounds the distance
anywhere by the nearest node's less how far the second link can move in between: a rotation by ``d`` about
an axis moves a point by at most ``d`` times its distance from a point of the axis. A link's points are
bounded by its boxes' corners (domains/pybullet/chain.py).

The tables depend on the robot's geometry alone, so one process shares them between worlds of one robot.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

import numpy as np
import pybullet as p

from domains.pybullet.chain import LinkChain

STEP = 0.05  # radians between nodes
CAP = 0.2  # metres: distances beyond this are stored as this (they only need to be large)

_TABLES: dict[
    tuple[str, int, int], np.ndarray
] = {}  # (urdf, link a, link b) -> node distances (nan: unknown)
_LOCK = threading.Lock()


def _between(chain: LinkChain, a: int, b: int) -> list[int] | None:
    """Positions in ``chain.links`` of the revolute joints on the way from link a up to link b (``a`` an
    ancestor of ``b``), or None when a is not an ancestor."""
    k = chain.order[b]
    joints = []
    while chain.links[k].index != a:
        if chain.links[k].index < 0:
            return None
        if chain.links[k].column is not None:
            joints.append(k)
        k = chain.order[chain.links[k].parent]
    return joints[::-1]


class PairTable:
    """The distance between links ``a`` (the ancestor) and ``b`` of a world's robot, bounded below for
    configurations ((n, dof) arrays) by :meth:`clearance`."""

    def __init__(self, world: Any, chain: LinkChain, a: int, b: int, joints: Sequence[int]):
        self.world, self.chain, self.a, self.b = world, chain, a, b
        self.joints = list(joints)  # positions in chain.links, the one nearer a first
        self.columns = [chain.links[k].column for k in self.joints]
        info = [p.getJointInfo(world.robot, chain.links[k].index, physicsClientId=world.cid) for k in joints]
        self.lo = np.array([i[8] for i in info])
        self.count = np.ceil((np.array([i[9] for i in info]) - self.lo) / STEP).astype(int) + 1
        key = (world.spec.urdf, a, b)
        with _LOCK:
            if key not in _TABLES:
                _TABLES[key] = np.full(tuple(self.count), np.nan)
            self.table = _TABLES[key]
        self.reach = self._reach()

    def _reach(self) -> np.ndarray:
        """Per joint, a bound on how far from its axis b's points can be, whatever the joints between."""
        chain = self.chain
        ref = np.zeros((1, self.world.dof))
        frames = chain.frames(ref)[0]
        kb = chain.order[self.b]
        corners = []
        for pc in chain.pieces:
            if pc.link == kb:
                for sign in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T:
                    corners.append(frames[kb, :3, :3] @ (pc.centre + sign * pc.half) + frames[kb, :3, 3])
        pts = np.array(corners)
        origins = [frames[k, :3, 3] for k in self.joints]
        last = float(np.max(np.linalg.norm(pts - origins[-1], axis=1)))
        if len(origins) == 1:
            return np.array([last])
        return np.array([last + float(np.linalg.norm(origins[1] - origins[0])), last])

    def clearance(self, confs: np.ndarray) -> np.ndarray:
        """(n,) lower bounds on the distance between the two links."""
        q = confs[:, self.columns]
        node = np.clip(np.rint((q - self.lo) / STEP).astype(int), 0, self.count - 1)
        idx = tuple(node.T)
        values = self.table[idx]
        missing = np.isnan(values)
        if missing.any():
            for n in {tuple(row) for row in node[missing].tolist()}:
                self.table[n] = self._distance(self.lo + STEP * np.array(n))
            values = self.table[idx]
        return values - np.sum(np.abs(q - (self.lo + STEP * node)) * self.reach, axis=1)

    def _distance(self, at: np.ndarray) -> float:
        """Bullet's distance between the links with the joints at ``at`` (the world's robot is posed there;
        every check poses it again before it collides anything)."""
        w = self.world
        for k, v in zip(self.joints, at.tolist(), strict=True):
            p.resetJointState(w.robot, self.chain.links[k].index, v, physicsClientId=w.cid)
        pts = p.getClosestPoints(w.robot, w.robot, CAP, self.a, self.b, physicsClientId=w.cid)
        return float(min([c[8] for c in pts], default=CAP))


def table_for(world: Any, chain: LinkChain, a: int, b: int, moving: frozenset[int]) -> PairTable | None:
    """A table for links a and b when one is the other's ancestor through one or two joints, all moving
    (one object per world's chain and pair)."""
    for x, y in ((a, b), (b, a)):
        joints = _between(chain, x, y)
        if joints is None or not 1 <= len(joints) <= 2:
            continue
        if all(chain.links[k].column in moving for k in joints):
            table: PairTable = chain.memo(("pair-table", x, y), lambda: PairTable(world, chain, x, y, joints))  # noqa: B023 (called at once)
            return table
    return None
