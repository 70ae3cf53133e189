"""A conservative broad phase for whole paths: which configurations are certainly collision-free, and for
the others, which pairs of objects could be touching.

Before Bullet's narrow phase (60-80 us a state: pose every link, ``performCollisionDetection``, read the
contacts) the planner asks this module about every state of a densified path at once. The robot's links
are oriented boxes that contain their collision shapes (domains/pybullet/chain.py), the held body is its
own box carried by the grasp frame, and what the full check tests them against is boxes too: the fixed
surfaces, the resting bodies (the target of a grasp among them), the floor. A pair is *apart* when its
boxes are apart by at least ``MARGIN``, tested coarse to fine: the axis-aligned bounds of one box per link,
the separating axis test of those oriented boxes, then the same test for the slab pieces of the links
still in doubt. A state whose pairs are all apart is free; for the others :meth:`BroadPhase.test` names
the pairs that are not (the caller asks Bullet about those pairs alone, or makes the full check).

Which pairs are tested is fixed by the configuration entries that move (``moving``): pairs that keep their
relative pose whatever those entries are (links joined by joints that do not move, a link that stands
still against the fixed world, the held body and the hand that holds it) are the same in every state, so
one full check that passed settles them; the caller must make one (``domains.pybullet.validity``).
Self-collision pairs follow the checker: Bullet never tests a parent link against its child, and the pairs
allowed at home and tuck are not collisions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p

from domains.poses import pose_quat
from domains.pybullet.chain import LinkChain, rotation, transform
from domains.pybullet.selfpairs import STEP, PairTable, table_for

MARGIN = 1e-3  # metres: "apart" means apart by this much (the frames agree with pybullet's to 1e-6 m)
FLOOR_DEPTH = 100.0  # the floor as a slab this thick under its plane, twice this wide
_EPS = 1e-9  # keeps the cross-product axes of parallel edges from separating boxes that touch


@dataclass(frozen=True)
class Pair:
    """Two objects Bullet could report in contact, as ``getClosestPoints`` names them; ``exact``: the full
    check also tests them by another rule (the mobile platform against a surface, footprint.py), so only the
    full check may clear them."""

    body_a: int
    link_a: int
    body_b: int
    link_b: int
    exact: bool = False
    mode: int | None = None  # of a combined phase: 0 the body resting, 1 the body in the hand, None both


def aabb_ext(rot: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Half extents of the axis-aligned bounds of oriented boxes."""
    return np.einsum("...ij,...j->...i", np.abs(rot), half)


def separated(ca, ra, ha, cb, rb, hb) -> np.ndarray:
    """Whether oriented boxes A and B (centres (k, 3), rotations (k, 3, 3), half extents (k, 3)) are disjoint:
    the separating axis test over the 15 axes of two boxes (3 + 3 face normals, 9 edge cross products)."""
    t = np.einsum("kji,kj->ki", ra, cb - ca)  # B's centre in A's frame
    r = np.einsum("kji,kjl->kil", ra, rb)  # B's axes in A's frame
    ar = np.abs(r) + _EPS
    sep = np.any(np.abs(t) > ha + np.einsum("kij,kj->ki", ar, hb), axis=1)
    tb = np.einsum("kij,ki->kj", r, t)
    sep |= np.any(np.abs(tb) > np.einsum("kij,ki->kj", ar, ha) + hb, axis=1)
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            lhs = np.abs(t[:, i2] * r[:, i1, j] - t[:, i1] * r[:, i2, j])
            rhs = (
                ha[:, i1] * ar[:, i2, j]
                + ha[:, i2] * ar[:, i1, j]
                + hb[:, j1] * ar[:, i, j2]
                + hb[:, j2] * ar[:, i, j1]
            )
            sep |= lhs > rhs
    return sep


def body_half(body: Any) -> np.ndarray:
    """Half extents of a scene body's box (an upright cylinder's bounding box)."""
    if body.shape == "box":
        return np.array(body.size, float) / 2
    r = body.size[0] / 2
    return np.array([r, r, body.size[2] / 2])


class BroadPhase:
    """The world's current scene (where every body rests, what is held, the grasp target) as boxes, for
    configurations that differ only in the entries ``moving``.

    ``test(confs)`` -> (free, states, pairs): ``free[i]`` when every pair that can change is apart in
    ``confs[i]``; else (``states[k]``, ``pairs[k]``) lists the pairs (indices into ``self.pairs``) that are
    not, state by state."""

    def __init__(
        self, world: Any, chain: LinkChain, moving: Sequence[int], resting: Sequence[float] | None = None
    ):
        """``resting``: the pose of the held body where it rests, for a phase of both modes at once (the
        body resting there, an obstacle of the links; and the body in the hand): build it with the body
        held, and read each pair's ``mode``."""
        self.chain = chain
        self.moving = frozenset(moving)
        obstacles = obstacles_of(world)
        if resting is not None:
            body = next(b for b in world.scene.bodies if world.ids[b.name] == world.held)
            pos, quat = pose_quat(resting)
            obstacles.append((world.held, np.array(pos, float), rotation(quat), body_half(body)))
        self.oc = np.array([o[1] for o in obstacles]).reshape(-1, 3)
        self.orot = np.array([o[2] for o in obstacles]).reshape(-1, 3, 3)
        self.oh = np.array([o[3] for o in obstacles]).reshape(-1, 3)
        self.oext = aabb_ext(self.orot, self.oh)
        # the rest depends on the robot, what it holds and which bodies are obstacles: made once per chain
        grasp = tuple(world.held_grasp["tf"]) if world.held is not None and world.held_grasp else None
        key = ("broadphase", self.moving, world.held, grasp, tuple(o[0] for o in obstacles), resting is None)
        layout = chain.memo(key, lambda: _Layout(world, chain, self.moving, [o[0] for o in obstacles]))
        self.layout = layout
        self.pairs = layout.pairs
        self.held = layout.held
        self._frame_of, self._lc, self._lh = layout.frame_of, layout.lc, layout.lh
        self._pc, self._ph = layout.pc, layout.ph
        self._obstacle_pairs, self._element_pairs = layout.obstacle_pairs, layout.element_pairs
        self._opieces, self._epieces, self._tables = layout.opieces, layout.epieces, layout.table_groups

    def _frames(self, frames: np.ndarray) -> np.ndarray:
        """(n, links + 1, 4, 4): every link's world frame (``frames``), then the held body's (identity when
        none)."""
        extra = np.broadcast_to(np.eye(4), (len(frames), 1, 4, 4))
        if self.held is not None:
            grasp, held = self.held
            extra = (frames[:, grasp] @ held)[:, None]
        return np.concatenate([frames, extra], axis=1)

    def test(
        self, confs, frames: np.ndarray | None = None, shared: dict[int, np.ndarray] | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``frames``: ``chain.frames(confs)`` when the caller has them; ``shared``: results that do not
        depend on the mode (the distance tables'), kept between the modes of one batch."""
        confs = np.atleast_2d(np.asarray(confs, float))
        if frames is None:
            frames = self.chain.frames(confs)
        shared = {} if shared is None else shared
        f = self._frames(frames)[:, self._frame_of]  # (n, elements, 4, 4)
        rot = f[..., :3, :3]
        c = np.einsum("neij,ej->nei", rot, self._lc) + f[..., :3, 3]
        ext = aabb_ext(rot, self._lh) + MARGIN
        states, pairs = [], []
        for table, world_side, flat in (
            (self._obstacle_pairs, True, self._opieces),
            (self._element_pairs, False, self._epieces),
        ):
            if not len(table):
                continue
            a, b, pid = table[:, 0], table[:, 1], table[:, 2]
            if world_side:
                near = np.all(np.abs(c[:, a] - self.oc[b]) <= ext[:, a] + self.oext[b], axis=2)
            else:
                near = np.all(np.abs(c[:, a] - c[:, b]) <= ext[:, a] + ext[:, b] - MARGIN, axis=2)
            i, k = np.nonzero(near)
            if not len(i):
                continue
            ea = a[k]
            if world_side:
                cb, rb, hb = self.oc[b[k]], self.orot[b[k]], self.oh[b[k]]
            else:
                cb, rb, hb = c[i, b[k]], rot[i, b[k]], self._lh[b[k]]
            keep = ~separated(c[i, ea], rot[i, ea], self._lh[ea] + MARGIN, cb, rb, hb)
            i, k = i[keep], k[keep]
            if not len(i):
                continue
            doubt = self._pieces_in_doubt(confs, f, i, k, table, world_side, flat)
            states.append(i[doubt])
            pairs.append(pid[k[doubt]])
        for g, group in enumerate(self._tables):
            if g not in shared:
                shared[g] = group.clearance(confs)
            i, k = np.nonzero(shared[g] <= MARGIN)
            states.append(i)
            pairs.append(group.pairs[k])
        si = np.concatenate(states) if states else np.zeros(0, int)
        pk = np.concatenate(pairs) if pairs else np.zeros(0, int)
        free = np.ones(len(confs), bool)
        free[si] = False
        return free, si, pk

    def _pieces_in_doubt(self, confs, f, i, k, table, world_side, flat) -> np.ndarray:
        """For the element pairs (state ``i``, pair row ``k``) whose link boxes overlap: whether some pair
        of their pieces does too."""
        sub, at = flat
        counts = at[k + 1] - at[k]
        row = np.repeat(np.arange(len(k)), counts)  # which (i, k) each piece pair belongs to
        offs = np.arange(len(row)) - np.repeat(np.cumsum(counts) - counts, counts)
        idx = at[k][row] + offs
        frames = self._frames_full(f, table[:, 0], i, k, row)
        if world_side:
            pa = sub[idx]
            ra, ca = self._piece_box(frames, pa)
            o = table[k[row], 1]
            apart = separated(ca, ra, self._ph[pa] + MARGIN, self.oc[o], self.orot[o], self.oh[o])
        else:
            pa, pb = sub[idx, 0], sub[idx, 1]
            ra, ca = self._piece_box(frames, pa)
            fb = f[i[row], table[k[row], 1]]
            rb, cb = self._piece_box(fb, pb)
            apart = separated(ca, ra, self._ph[pa] + MARGIN, cb, rb, self._ph[pb])
        doubt = np.zeros(len(k), bool)
        doubt[row[~apart]] = True
        return doubt

    @staticmethod
    def _frames_full(f, first, i, k, row):
        return f[i[row], first[k[row]]]

    def _piece_box(self, frames: np.ndarray, piece: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rot = frames[:, :3, :3]
        return rot, np.einsum("kij,kj->ki", rot, self._pc[piece]) + frames[:, :3, 3]


class _Layout:
    """The robot side of a :class:`BroadPhase`: its elements (links with geometry, the held body) and their
    pieces, which pairs are tested and how (boxes, or a distance table for a forearm and its wrist)."""

    def __init__(self, world: Any, chain: LinkChain, moving: frozenset[int], obstacle_uids: list[int]):
        robot = world.robot
        surfaces = set(world.fixed.values())
        links = chain.links
        group = _groups(chain, moving)
        base_moves = chain.mobile and bool(moving & {0, 1, 2})
        owner = [(robot, links[k].index, group[k], k) for k in chain.geometric]
        lc = [c for c, _ in chain.link_boxes]
        lh = [h for _, h in chain.link_boxes]
        pieces = [[m for m, pc in enumerate(chain.pieces) if pc.link == k] for k in chain.geometric]
        pc_c = [pc.centre for pc in chain.pieces]
        pc_h = [pc.half for pc in chain.pieces]
        self.held: tuple[int, np.ndarray] | None = None
        if world.held is not None:
            body = next(b for b in world.scene.bodies if world.ids[b.name] == world.held)
            grasp = chain.order[world.spec.grasp_link]
            self.held = (grasp, transform(*world.held_in_grasp()))
            owner.append((world.held, -1, group[grasp], len(links)))  # frame slot len(links): the body's
            lc.append(np.zeros(3))
            lh.append(body_half(body))
            pieces.append([len(pc_c)])
            pc_c.append(np.zeros(3))
            pc_h.append(body_half(body))
        self.frame_of = np.array([o[3] for o in owner])  # element -> slot in the (links + held) frames
        self.lc, self.lh = np.array(lc), np.array(lh)
        self.pc, self.ph = np.array(pc_c), np.array(pc_h)

        self.pairs: list[Pair] = []
        obstacle_pairs: list[tuple[int, int, int]] = []  # element, obstacle, pair id
        element_pairs: list[tuple[int, int, int]] = []  # element, element, pair id
        for e, (body, link, g, _slot) in enumerate(owner):
            if g == 0 and not base_moves:
                continue  # stands still against the fixed world: settled by one full check
            for o, uid in enumerate(obstacle_uids):
                if uid == world.floor and body == robot and link == -1:
                    continue  # the base stands on the floor (the checker excuses it)
                if body == uid:
                    continue  # the held body and its own resting place (a phase of both modes)
                exact = chain.mobile and body == robot and link == -1 and uid in surfaces
                mode = 1 if body == world.held else (0 if uid == world.held else None)
                obstacle_pairs.append((e, o, len(self.pairs)))
                self.pairs.append(Pair(body, link, uid, -1, exact, mode))
        parent = {link.index: link.parent for link in links}
        allowed = world.checker.allowed_self
        self.tables: list[tuple[PairTable, int]] = []  # self pairs told apart by a distance table
        for a in range(len(owner)):
            for b in range(a + 1, len(owner)):
                (ba, la, ga, _), (bb, lb, gb, _) = owner[a], owner[b]
                if ga == gb:
                    continue  # one rigid group: settled by one full check
                if ba == bb == robot and (
                    parent[la] == lb or parent[lb] == la or (min(la, lb), max(la, lb)) in allowed
                ):
                    continue
                table = table_for(world, chain, la, lb, moving) if ba == bb == robot else None
                if table is not None and table.lowest > MARGIN:
                    continue  # never within the margin, in any posture
                if table is not None:
                    self.tables.append((table, len(self.pairs)))
                else:
                    element_pairs.append((a, b, len(self.pairs)))
                self.pairs.append(Pair(ba, la, bb, lb, mode=1 if world.held in (ba, bb) else None))
        self.obstacle_pairs = np.array(obstacle_pairs, int).reshape(-1, 3)
        self.element_pairs = np.array(element_pairs, int).reshape(-1, 3)
        # the piece pairs of each element pair, flattened: sub[at[k]:at[k + 1]]
        self.opieces = _flatten([pieces[e] for e, _, _ in obstacle_pairs], None)
        self.epieces = _flatten(
            [[(x, y) for x in pieces[a] for y in pieces[b]] for a, b, _ in element_pairs], True
        )
        # the tables over the same joints, looked up together (the forearm against the wrist and the hand)
        by_joints: dict[tuple[int | None, ...], list[tuple[PairTable, int]]] = {}
        for table, pid in self.tables:
            by_joints.setdefault(tuple(table.columns), []).append((table, pid))
        self.table_groups = [_TableGroup(g) for g in by_joints.values()]


class _TableGroup:
    """Distance tables over the same joints and grid, stacked: one lookup for all their pairs."""

    def __init__(self, tables: list[tuple[PairTable, int]]):
        first = tables[0][0]
        self.columns, self.lo, self.count = first.columns, first.lo, first.count
        self.values = np.stack([t.table for t, _ in tables])  # (k, *grid)
        self.reach = np.stack([t.reach for t, _ in tables])  # (k, joints)
        self.pairs = np.array([pid for _, pid in tables])

    def clearance(self, confs: np.ndarray) -> np.ndarray:
        """(n, k) lower bounds on each pair's distance (PairTable.clearance, for all k at once)."""
        q = confs[:, self.columns]
        node = np.clip(np.rint((q - self.lo) / STEP).astype(int), 0, self.count - 1)
        values = self.values[(slice(None), *node.T)].T  # (n, k)
        return values - np.abs(q - (self.lo + STEP * node)) @ self.reach.T


def _groups(chain: LinkChain, moving: frozenset[int]) -> list[int]:
    """A rigid-group id per link of the chain: a link joins its parent's group unless its joint moves.
    Group 0 is the root's."""
    group: dict[int, int] = {}
    out: list[int] = []
    for link in chain.links:
        if link.index < 0:
            g = 0
        elif link.column is not None and link.column in moving:
            g = len(out)  # a new group, named after its first link
        else:
            g = group[link.parent]
        group[link.index] = g
        out.append(g)
    return out


def obstacles_of(world: Any) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """What the robot may hit, as oriented boxes (uid, centre, rotation, half extents): the fixed surfaces,
    the bodies not in the hand, the floor (a slab under its plane)."""
    fixed, halves = world.chain().memo("fixed-obstacles", lambda: _fixed_obstacles(world))
    out = list(fixed[:-1] if world.floor is not None else fixed)
    for b in world.scene.bodies:
        uid = world.ids[b.name]
        if uid != world.held:
            pos, quat = p.getBasePositionAndOrientation(uid, physicsClientId=world.cid)
            out.append((uid, np.array(pos, float), rotation(quat), halves[b.name]))
    if world.floor is not None:
        out.append(fixed[-1])
    return out


def _fixed_obstacles(world: Any) -> tuple[list[tuple[int, np.ndarray, np.ndarray, np.ndarray]], dict]:
    """What never moves in a world (the surfaces, then the floor), and the bodies' half extents: read once.
    The arrays are shared: read-only."""
    out = []
    for s in world.scene.surfaces:
        rot = rotation(p.getQuaternionFromEuler([0, 0, s.pose[3]]))
        out.append((world.fixed[s.name], np.array(s.pose[:3], float), rot, np.array(s.size, float) / 2))
    if world.floor is not None:
        z = world.scene.floor.z - FLOOR_DEPTH
        out.append((world.floor, np.array([0.0, 0.0, z]), np.eye(3), np.full(3, FLOOR_DEPTH)))
    for _uid, *arrays in out:
        for a in arrays:
            a.setflags(write=False)
    halves = {b.name: body_half(b) for b in world.scene.bodies}
    for h in halves.values():
        h.setflags(write=False)
    return out, halves


def _flatten(groups: list[list[Any]], pairs: bool | None) -> tuple[np.ndarray, np.ndarray]:
    """Lists of piece indices (or piece pairs) as one array and the offsets where each list starts."""
    at = np.cumsum([0, *(len(g) for g in groups)])
    flat = [x for g in groups for x in g]
    width = (0, 2) if pairs else (0,)
    return (np.array(flat, int) if flat else np.zeros(width, int)), at
