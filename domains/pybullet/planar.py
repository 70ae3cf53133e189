"""The broad phase of base motions (domains/pybullet/broadphase.py has the arm's): the arm keeps its
joints, so the robot and what it holds move as one rigid body in the plane, and the test is planar.

Each piece of the robot is bounded by an upright box in the base frame and each obstacle by an upright box
(a turned body by its axis-aligned bounds); a piece and an obstacle apart in height never meet, and a pair
inside an exact one (a link above the platform, a body on a counter: the platform against the counter
settles it) is not tested. The obstacles' footprints, grown by the reach of the pieces at their height,
serve the base's path planner (domains/pybullet/base_paths.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from domains.pybullet.broadphase import MARGIN, Pair, aabb_ext, body_half, obstacles_of
from domains.pybullet.chain import LinkChain, transform


class PlanarPhase:
    """The broad phase of base motions: the arm keeps its joints, so the robot and what it holds move as
    one rigid body in the plane. Each piece of it is bounded by an upright box in the base frame, each
    obstacle by an upright box (a turned body by its axis-aligned bounds), and the separating axis test
    is the planar one (four edge normals). A piece and an obstacle whose heights are apart never meet.
    Same interface as :class:`BroadPhase`; ``footprints`` serves the base's path planner."""

    def __init__(self, world: Any, chain: LinkChain, arm: Sequence[float]):
        grasp = tuple(world.held_grasp["tf"]) if world.held is not None and world.held_grasp else None
        key = ("planar", tuple(float(v) for v in arm), world.held, grasp)
        self.elements, owners = chain.memo(key, lambda: _planar_elements(world, chain, arm))
        self.obstacles, uids = _obstacles(world)  # x, y, yaw, hx, hy, z0, z1 and the uids
        el, ob = self.elements, self.obstacles
        # pairs that can meet: heights within the margin, and not the base on the floor it stands on
        meet = (
            np.maximum(el[:, None, 4], ob[None, :, 5]) - np.minimum(el[:, None, 5], ob[None, :, 6]) <= MARGIN
        )
        root = (owners[:, 0] == world.robot) & (owners[:, 1] == -1)
        if world.floor is not None:
            meet[root[:, None] & (uids[None, :] == world.floor)] = False
        surfaces = set(world.fixed.values())
        exact = root[:, None] & np.isin(uids, list(surfaces))[None, :] & meet
        # a pair is settled by an exact one (in doubt, the full check) whose piece holds this piece and whose
        # obstacle holds this obstacle, in the plane: the counter's pair settles the body on the counter
        meet &= ~_dominated(el, ob, meet, exact)
        e, o = np.nonzero(meet)
        self._rows = np.stack([e, o, np.arange(len(e))], axis=1).reshape(-1, 3)
        own, ids, base = owners.tolist(), uids.tolist(), root.tolist()
        self.pairs = [
            Pair(own[a][0], own[a][1], ids[b], -1, base[a] and ids[b] in surfaces)
            for a, b in zip(e.tolist(), o.tolist(), strict=True)
        ]
        self._footprints: list[tuple[float, float, float, float, float, float]] | None = None
        # circumscribed radii: a pair whose centres are farther apart than theirs is apart
        radius = np.hypot(el[e, 2], el[e, 3]) + np.hypot(ob[o, 3], ob[o, 4]) + MARGIN
        # the pairs' columns, gathered once: ``test`` runs per path
        self._el, self._ob, self._r2 = el[e], ob[o], radius**2
        self._ex, self._ey = self._el[:, 0], self._el[:, 1]
        self._ox, self._oy = self._ob[:, 0], self._ob[:, 1]
        self._cb, self._sb = np.cos(self._ob[:, 2]), np.sin(self._ob[:, 2])

    def test(
        self, confs, frames: None = None, shared: None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        confs = np.atleast_2d(np.asarray(confs, float))
        free = np.ones(len(confs), bool)
        if not len(self._rows):
            return free, np.zeros(0, int), np.zeros(0, int)
        ct, st = np.cos(confs[:, 2:3]), np.sin(confs[:, 2:3])
        ax = confs[:, 0:1] + ct * self._ex - st * self._ey  # (n, pairs): the pieces' centres in the plane
        ay = confs[:, 1:2] + st * self._ex + ct * self._ey
        dx, dy = self._ox - ax, self._oy - ay
        i, k = np.nonzero(dx * dx + dy * dy <= self._r2)  # the rest are apart
        dx, dy, ct, st = dx[i, k], dy[i, k], ct[i, 0], st[i, 0]
        el, ob, cb, sb = self._el[k], self._ob[k], self._cb[k], self._sb[k]
        c = np.abs(ct * cb + st * sb)  # |cos| and |sin| of the yaw between them
        s = np.abs(sb * ct - cb * st)
        ahx, ahy, bhx, bhy = el[:, 2], el[:, 3], ob[:, 3], ob[:, 4]
        gap = np.abs(dx * ct + dy * st) - ahx - bhx * c - bhy * s
        gap = np.maximum(gap, np.abs(dy * ct - dx * st) - ahy - bhx * s - bhy * c)
        gap = np.maximum(gap, np.abs(dx * cb + dy * sb) - bhx - ahx * c - ahy * s)
        gap = np.maximum(gap, np.abs(dy * cb - dx * sb) - bhy - ahx * s - ahy * c)
        near = gap <= MARGIN
        i, k = i[near], k[near]
        free[i] = False
        return free, i, self._rows[k, 2]

    def footprints(self) -> list[tuple[float, float, float, float, float, float]]:
        """The obstacles some piece can reach, as (x, y, yaw, hx, hy, reach): ``reach`` is how far from the
        base's centre those pieces extend, whatever the yaw (plus the margin)."""
        if self._footprints is None:
            self._footprints = self._make_footprints()
        return self._footprints

    def _make_footprints(self) -> list[tuple[float, float, float, float, float, float]]:
        out = []
        for o in sorted(set(self._rows[:, 1].tolist())):
            el = self.elements[self._rows[self._rows[:, 1] == o, 0]]
            reach = float(np.max(np.hypot(np.abs(el[:, 0]) + el[:, 2], np.abs(el[:, 1]) + el[:, 3])))
            x, y, yaw, hx, hy = self.obstacles[o, :5]
            out.append((x, y, yaw, hx, hy, reach + MARGIN))
        return out


def _dominated(el: np.ndarray, ob: np.ndarray, meet: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """(elements, obstacles) booleans: pair (e, o) need not be tested because an exact pair (d, o2) covers it:
    e's box lies in d's (in the base frame) and o's in o2's (in the plane), so d apart from o2 in the plane
    puts e apart from o."""
    if not exact.any():
        return np.zeros_like(meet)
    # e within d: both upright in the base frame
    e_in_d = (np.abs(el[:, None, 0] - el[None, :, 0]) + el[:, None, 2] <= el[None, :, 2]) & (
        np.abs(el[:, None, 1] - el[None, :, 1]) + el[:, None, 3] <= el[None, :, 3]
    )  # [e, d]
    c, sn = np.cos(ob[:, 2]), np.sin(ob[:, 2])
    u = np.array([-1, -1, 1, 1])[None, :] * ob[:, 3:4]
    v = np.array([-1, 1, -1, 1])[None, :] * ob[:, 4:5]
    cx = ob[:, 0:1] + u * c[:, None] - v * sn[:, None]  # (o, 4): the obstacles' corners
    cy = ob[:, 1:2] + u * sn[:, None] + v * c[:, None]
    du, dv = cx[:, None, :] - ob[None, :, 0, None], cy[:, None, :] - ob[None, :, 1, None]  # (o, o2, 4)
    o_in_o2 = np.all(
        (np.abs(du * c[None, :, None] + dv * sn[None, :, None]) <= ob[None, :, 3, None])
        & (np.abs(-du * sn[None, :, None] + dv * c[None, :, None]) <= ob[None, :, 4, None]),
        axis=2,
    )  # [o, o2]
    # covers[e, o]: how many exact pairs (d, o2) hold (e, o), itself counted when it is exact
    ind, ino = e_in_d.astype(np.int64), o_in_o2.astype(np.int64)
    covers = ind @ exact.astype(np.int64) @ ino.T
    itself = exact & np.diag(e_in_d)[:, None] & np.diag(o_in_o2)[None, :]
    return (covers - itself > 0) & meet


def _obstacles(world: Any) -> tuple[np.ndarray, np.ndarray]:
    """The obstacles as upright boxes (x, y, yaw, hx, hy, z0, z1): an upright one with its own yaw, a
    tilted one by its axis-aligned bounds; and their uids."""
    found = obstacles_of(world)
    if not found:
        return np.zeros((0, 7)), np.zeros(0, int)
    uids = np.array([o[0] for o in found], int)
    c = np.array([o[1] for o in found], float)
    rot = np.array([o[2] for o in found], float)
    half = np.array([o[3] for o in found], float)
    upright = np.abs(rot[:, 2, 2]) > 1 - 1e-9
    yaw = np.where(upright, np.arctan2(rot[:, 1, 0], rot[:, 0, 0]), 0.0)
    ext = np.where(upright[:, None], half, aabb_ext(rot, half))
    boxes = np.column_stack(
        [c[:, 0], c[:, 1], yaw, ext[:, 0], ext[:, 1], c[:, 2] - ext[:, 2], c[:, 2] + ext[:, 2]]
    )
    return boxes, uids


def _planar_elements(world: Any, chain: LinkChain, arm: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The robot's pieces and the held body as upright boxes in the base frame (cx, cy, hx, hy, z0, z1, in
    world heights), with their (body, link)."""
    # the base at the origin of the plane; the arm's frames are shared by whatever is held
    arm_key = ("planar-frames", tuple(float(v) for v in arm))
    frames = chain.memo(arm_key, lambda: chain.frames(np.array([[0.0, 0.0, 0.0, *arm]]))[0])
    links, centres, halves = chain.memo("piece-arrays", lambda: _piece_arrays(chain))
    owners = [(world.robot, chain.links[k].index) for k in links.tolist()]
    boxes = _upright(frames[links], centres, halves)
    if world.held is not None:
        body = next(b for b in world.scene.bodies if world.ids[b.name] == world.held)
        f = frames[chain.order[world.spec.grasp_link]] @ transform(*world.held_in_grasp())
        boxes = np.vstack([boxes, _upright(f[None], np.zeros((1, 3)), body_half(body)[None])])
        owners.append((world.held, -1))
    return boxes, np.array(owners, int)


def _piece_arrays(chain: LinkChain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The chain's pieces as arrays: their links' positions in ``chain.links``, centres, half extents."""
    pieces = chain.pieces
    return (
        np.array([pc.link for pc in pieces], int),
        np.array([pc.centre for pc in pieces], float).reshape(-1, 3),
        np.array([pc.half for pc in pieces], float).reshape(-1, 3),
    )


def _upright(frames: np.ndarray, centres: np.ndarray, halves: np.ndarray) -> np.ndarray:
    """Oriented boxes (each in its frame of ``frames``, (k, 4, 4)) bounded by upright boxes: (k, 6) rows of
    (cx, cy, hx, hy, z0, z1)."""
    rot = frames[:, :3, :3]
    c = np.einsum("kij,kj->ki", rot, centres) + frames[:, :3, 3]
    ext = aabb_ext(rot, halves)
    return np.column_stack([c[:, 0], c[:, 1], ext[:, 0], ext[:, 1], c[:, 2] - ext[:, 2], c[:, 2] + ext[:, 2]])
