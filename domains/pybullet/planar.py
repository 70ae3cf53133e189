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
        obstacles = []  # uid, x, y, yaw, hx, hy, z0, z1
        for uid, c, rot, half in obstacles_of(world):
            if abs(rot[2, 2]) > 1 - 1e-9:  # upright: its own yaw
                yaw, (hx, hy, hz) = float(np.arctan2(rot[1, 0], rot[0, 0])), half
            else:  # tilted: its axis-aligned bounds
                yaw, (hx, hy, hz) = 0.0, aabb_ext(rot, half)
            obstacles.append((uid, c[0], c[1], yaw, hx, hy, c[2] - hz, c[2] + hz))
        self.obstacles = np.array([o[1:] for o in obstacles], float).reshape(-1, 7)
        uids = np.array([o[0] for o in obstacles], int)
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
        self._radius = np.hypot(el[e, 2], el[e, 3]) + np.hypot(ob[o, 3], ob[o, 4]) + MARGIN

    def test(
        self, confs, frames: None = None, shared: None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        confs = np.atleast_2d(np.asarray(confs, float))
        free = np.ones(len(confs), bool)
        if not len(self._rows):
            return free, np.zeros(0, int), np.zeros(0, int)
        e, o = self._rows[:, 0], self._rows[:, 1]
        el, ob = self.elements[e], self.obstacles[o]
        ct, st = np.cos(confs[:, 2:3]), np.sin(confs[:, 2:3])
        ax = confs[:, 0:1] + ct * el[:, 0] - st * el[:, 1]  # (n, pairs): the pieces' centres in the plane
        ay = confs[:, 1:2] + st * el[:, 0] + ct * el[:, 1]
        dx, dy = ob[:, 0] - ax, ob[:, 1] - ay
        i, k = np.nonzero(dx * dx + dy * dy <= self._radius**2)  # the rest are apart
        dx, dy, ct, st = dx[i, k], dy[i, k], ct[i, 0], st[i, 0]
        el, ob = el[k], ob[k]
        cb, sb = np.cos(ob[:, 2]), np.sin(ob[:, 2])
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
    out = np.zeros_like(meet)
    ds, o2s = np.nonzero(exact)
    if not len(ds):
        return out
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
    for d, o2 in zip(ds.tolist(), o2s.tolist(), strict=True):
        cover = e_in_d[:, d][:, None] & o_in_o2[:, o2][None, :]
        cover[d, o2] = False  # not itself
        out |= cover & meet
    return out


def _planar_elements(world: Any, chain: LinkChain, arm: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The robot's pieces and the held body as upright boxes in the base frame (cx, cy, hx, hy, z0, z1, in
    world heights), with their (body, link)."""
    frames = chain.frames(np.array([[0.0, 0.0, 0.0, *arm]]))[0]  # the base at the origin of the plane
    owners, boxes = [], []
    for pc in chain.pieces:
        boxes.append(_upright(frames[pc.link], pc.centre, pc.half))
        owners.append((world.robot, chain.links[pc.link].index))
    if world.held is not None:
        body = next(b for b in world.scene.bodies if world.ids[b.name] == world.held)
        f = frames[chain.order[world.spec.grasp_link]] @ transform(*world.held_in_grasp())
        boxes.append(_upright(f, np.zeros(3), body_half(body)))
        owners.append((world.held, -1))
    return np.array(boxes), np.array(owners, int)


def _upright(frame: np.ndarray, centre: np.ndarray, half: np.ndarray) -> list[float]:
    """An oriented box (in ``frame``) bounded by an upright box: (cx, cy, hx, hy, z0, z1)."""
    c = frame[:3, :3] @ centre + frame[:3, 3]
    ext = aabb_ext(frame[:3, :3], half)
    return [c[0], c[1], ext[0], ext[1], c[2] - ext[2], c[2] + ext[2]]
