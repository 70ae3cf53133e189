"""Lower bounds on the distance between two links of the arm whose relative pose turns on one or two
joints, from a table of Bullet's own distances.

Boxes cannot tell the forearm (panda_link5) from the wrist and hand (panda_link7, panda_hand): they are
about 2 cm apart in most postures, less than the boxes' slack, and the pair can collide (the validator's
mutation table folds the wrist into the forearm). But their relative pose depends on joints 6 and 7 only.
:class:`PairTable` keeps Bullet's distance between the two links (``getClosestPoints``, the shapes the full
check collides) at the nodes of a grid over those joints, and bounds the distance anywhere by the nearest
node's less how far the second link can move in between: a rotation by ``d`` about an axis moves a point by
at most ``d`` times its distance from a point of the axis. A link's points are bounded by its boxes'
corners (domains/pybullet/chain.py). A pair whose bound stays above the broad phase's margin on the whole
grid (``lowest``) can never touch (the upper arm and the forearm, 11 cm apart at the least): it is not
tested at all.

A table depends on the robot's geometry alone: it is computed once per machine (about 0.3 s for two
joints) and kept beside the cached URDFs (``ETAMP_CACHE``), under the URDF's digest.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p

from domains.pybullet.chain import LinkChain
from domains.pybullet.robots import cache_dir

STEP = 0.05  # radians between nodes
CAP = 0.2  # metres: distances beyond this are stored as this (they only need to be large)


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
    configurations ((n, dof) arrays) by :meth:`clearance`, and everywhere by ``lowest``."""

    def __init__(self, world: Any, chain: LinkChain, a: int, b: int, joints: Sequence[int]):
        self.a, self.b = a, b
        self.joints = list(joints)  # positions in chain.links, the one nearer a first
        self.columns = [chain.links[k].column for k in self.joints]
        info = [p.getJointInfo(world.robot, chain.links[k].index, physicsClientId=world.cid) for k in joints]
        self.lo = np.array([i[8] for i in info])
        self.count = np.ceil((np.array([i[9] for i in info]) - self.lo) / STEP).astype(int) + 1
        self.reach = _reach(world, chain, b, self.joints)
        self.table = _load_or_compute(world, chain, a, b, self.joints, self.lo, self.count)
        self.lowest = float(self.table.min()) - STEP / 2 * float(self.reach.sum())

    def clearance(self, confs: np.ndarray) -> np.ndarray:
        """(n,) lower bounds on the distance between the two links."""
        q = confs[:, self.columns]
        node = np.clip(np.rint((q - self.lo) / STEP).astype(int), 0, self.count - 1)
        values = self.table[tuple(node.T)]
        return values - np.sum(np.abs(q - (self.lo + STEP * node)) * self.reach, axis=1)


def _reach(world: Any, chain: LinkChain, b: int, joints: list[int]) -> np.ndarray:
    """Per joint, a bound on how far from its axis b's points can be, whatever the joints between."""
    frames = chain.frames(np.zeros((1, world.dof)))[0]
    kb = chain.order[b]
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    pts = np.array(
        [
            frames[kb, :3, :3] @ (pc.centre + sign * pc.half) + frames[kb, :3, 3]
            for pc in chain.pieces
            if pc.link == kb
            for sign in signs
        ]
    )
    origins = [frames[k, :3, 3] for k in joints]
    last = float(np.max(np.linalg.norm(pts - origins[-1], axis=1)))
    if len(origins) == 1:
        return np.array([last])
    return np.array([last + float(np.linalg.norm(origins[1] - origins[0])), last])


def _load_or_compute(world: Any, chain: LinkChain, a: int, b: int, joints, lo, count) -> np.ndarray:
    digest = hashlib.sha1(Path(world.spec.urdf).read_bytes()).hexdigest()[:12]
    path = cache_dir() / f"pairtable-{digest}-{a}-{b}-{STEP:g}-{CAP:g}.npy"
    if path.exists():
        table = np.load(path)
        if table.shape == tuple(count):
            return table
    table = np.empty(tuple(count))
    links = [chain.links[k].index for k in joints]
    for node in np.ndindex(*count):
        for link, v in zip(links, (lo + STEP * np.array(node)).tolist(), strict=True):
            p.resetJointState(world.robot, link, v, physicsClientId=world.cid)
        pts = p.getClosestPoints(world.robot, world.robot, CAP, a, b, physicsClientId=world.cid)
        table[node] = min([c[8] for c in pts], default=CAP)
    tmp = path.with_suffix(f".{os.getpid()}.tmp.npy")
    np.save(tmp, table)
    os.replace(tmp, path)  # atomic: concurrent workers never read half a table
    return table


def table_for(world: Any, chain: LinkChain, a: int, b: int, moving: frozenset[int]) -> PairTable | None:
    """A table for links a and b when one is the other's ancestor through one or two joints, all moving
    (one object per world's chain and pair)."""
    for x, y in ((a, b), (b, a)):
        joints = _between(chain, x, y)
        if joints is None or not 1 <= len(joints) <= 2:
            continue
        if all(chain.links[k].column in moving for k in joints):
            key = ("pair-table", x, y)
            table: PairTable = chain.memo(key, lambda: PairTable(world, chain, x, y, joints))  # noqa: B023
            return table
    return None
