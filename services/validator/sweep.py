"""Check a robot motion densely: joint limits, the floor, collisions (robot vs world, self, held body vs world
and robot) at every interpolated state.

States are handled in batches: forward kinematics and every link's world bounding box for all states at
once (numpy), then FCL narrow-phase queries only for the (state, pair) candidates whose boxes overlap, in
state order, stopping at each check's first violation. The allow-list is the validator's own: adjacent links
(from the URDF) never count as self-collision; the finger pads may touch the held body (and the body being
grasped, when the hand is within the grasp tolerance of its grasp) as deep as ``tolerances.FINGER_PAD``
along the closing axis; nothing else may touch anything deeper than ``tolerances.PENETRATION``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import fcl
import numpy as np

from services.validator import spatial, tolerances
from services.validator.robot import FINGERS, GRASP_FRAME, HAND, RobotModel
from services.validator.world import Solid, contact, penetration


@dataclass(frozen=True)
class Hit:
    step: int
    kind: str
    objects: tuple[str, ...]
    message: str


@dataclass
class Grip:
    """A body and the grasp (grasp frame in the body frame, 4x4) it is held or about to be held with."""

    solid: Solid
    grasp: np.ndarray

    @property
    def body_from_hand(self) -> np.ndarray:
        return spatial.invert(self.grasp)


def interpolate(path: Sequence[Sequence[float]], step: float) -> np.ndarray:
    """Dense states: no coordinate changes by more than ``step`` between neighbours (waypoints kept)."""
    pts = np.asarray(path, float)
    if len(pts) < 2:
        return pts.copy()
    out = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n = max(1, math.ceil(float(np.max(np.abs(b - a))) / step - 1e-9))
        f = (np.arange(1, n + 1) / n)[:, None]
        out.append(a + (b - a) * f)
    return np.concatenate(out)


def _aabbs(transforms: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World bounding boxes of a vertex set under (N, 4, 4) transforms: exact for the hull (a batched
    matmul: about 20 times faster than the equivalent einsum)."""
    pts = np.matmul(transforms[:, :3, :3], vertices.T)  # (N, 3, V)
    t = transforms[:, :3, 3]
    return pts.min(axis=2) + t, pts.max(axis=2) + t


def _overlap(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    overlapping: np.ndarray = np.all((lo_a <= hi_b) & (lo_b <= hi_a), axis=-1)
    return overlapping


def _label(link: str) -> str:
    return f"robot link {link}"


class Sweeper:
    """Dense motion checks for one robot in one scene (reused for every action of a plan)."""

    def __init__(self, robot: RobotModel, base: Sequence[float], floor_z: float | None):
        self.robot = robot
        x, y, z, yaw = (float(v) for v in base)
        self.base = (x, y, z, yaw)
        self.floor_z = floor_z
        self.parts = robot.parts
        self.objs = [fcl.CollisionObject(p.geometry, fcl.Transform()) for p in self.parts]
        self.self_pairs = np.array(robot.self_pairs(), int).reshape(-1, 2)
        self.finger = np.array([p.link in FINGERS for p in self.parts])
        self.root = np.array([p.link == robot.root for p in self.parts])
        self.states_checked = 0

    # ------------------------------------------------------------ entry point

    def sweep(
        self,
        confs: np.ndarray,
        obstacles: Sequence[Solid],
        held: Grip | None = None,
        target: Grip | None = None,
        offset: int = 0,
    ) -> list[Hit]:
        """The violations along ``confs`` (N, dof), earliest first: the first of each kind and obstacle
        (so one collision does not hide another further on). ``obstacles`` stay put; ``held`` moves
        rigidly with the grasp frame; ``target`` rests where it is and may be touched by the finger pads
        while the hand is at its grasp. Step numbers start at ``offset``."""
        confs = np.atleast_2d(np.asarray(confs, float))
        self.states_checked += len(confs)
        frames = self.robot.forward(confs, self.base)
        tf = np.stack([frames[p.link] for p in self.parts], axis=1)  # (N, P, 4, 4)
        boxes = [_aabbs(tf[:, i], p.vertices) for i, p in enumerate(self.parts)]
        lo = np.stack([b[0] for b in boxes], axis=1)  # (N, P, 3)
        hi = np.stack([b[1] for b in boxes], axis=1)
        hand = frames[GRASP_FRAME]
        closing = frames[HAND][:, :3, 1]  # the fingers move along the hand's y axis
        held_tf = hand @ held.body_from_hand if held is not None else None
        self._set: dict[int, int] = {}
        hits = [
            self._limits(confs),
            *self._floor(lo, held, held_tf),
            *self._world(tf, lo, hi, obstacles),
            self._self(tf, lo, hi),
        ]
        if held is not None and held_tf is not None:
            hits += [
                *self._held_world(held, held_tf, obstacles),
                self._held_robot(held, held_tf, tf, lo, hi, closing),
            ]
        if target is not None:
            hits.append(self._target(target, tf, lo, hi, hand, closing))
        found = sorted((h for h in hits if h is not None), key=lambda h: h.step)
        return [Hit(h.step + offset, h.kind, h.objects, h.message) for h in found]

    # ------------------------------------------------------------ helpers

    def _pose_part(self, tf: np.ndarray, n: int, i: int) -> fcl.CollisionObject:
        if self._set.get(i) != n:
            t = tf[n, i]
            self.objs[i].setTransform(fcl.Transform(t[:3, :3], t[:3, 3]))
            self._set[i] = n
        return self.objs[i]

    # ------------------------------------------------------------ checks

    def _limits(self, confs: np.ndarray) -> Hit | None:
        bad = (confs < self.robot.lower - tolerances.JOINT_LIMIT) | (
            confs > self.robot.upper + tolerances.JOINT_LIMIT
        )
        if not bad.any():
            return None
        n, j = (int(v[0]) for v in np.nonzero(bad))
        name = self.robot.joint_names[j]
        return Hit(
            n,
            "joint-limit",
            (name, "its limit"),
            f"joint {name} = {confs[n, j]:.4f} rad is outside its limits "
            f"[{self.robot.lower[j]:.4f}, {self.robot.upper[j]:.4f}]",
        )

    def _floor(self, lo: np.ndarray, held: Grip | None, held_tf: np.ndarray | None) -> list[Hit]:
        if self.floor_z is None:
            return []
        limit = self.floor_z - tolerances.FLOOR
        low = lo[:, :, 2] < limit
        low[:, self.root] = False  # the root link stands on the floor
        hits = []
        if low.any():
            n, i = (int(v[0]) for v in np.nonzero(low))
            link = self.parts[i].link
            depth = self.floor_z - lo[n, i, 2]
            hits.append(
                Hit(
                    n,
                    "floor",
                    (_label(link), "the floor"),
                    f"{_label(link)} reaches {depth * 1000:.1f} mm below the floor (z = {self.floor_z:g})",
                )
            )
        if held is not None and held_tf is not None:  # at the grasp it still rests where it stood
            z = held.solid.lowest(held_tf)
            low_held = z < self.floor_z - tolerances.HELD_PENETRATION
            if low_held.any():
                n = int(np.argmax(low_held))
                hits.append(
                    Hit(
                        n,
                        "floor",
                        (f"held {held.solid.name}", "the floor"),
                        f"held {held.solid.name} reaches {(self.floor_z - z[n]) * 1000:.1f} mm below the "
                        "floor",
                    )
                )
        return hits

    def _world(self, tf: np.ndarray, lo: np.ndarray, hi: np.ndarray, obstacles: Sequence[Solid]) -> list[Hit]:
        """The first collision of the robot with each obstacle."""
        if not obstacles:
            return []
        olo = np.stack([o.aabb()[0] for o in obstacles])
        ohi = np.stack([o.aabb()[1] for o in obstacles])
        cand = _overlap(lo[:, :, None, :], hi[:, :, None, :], olo[None, None], ohi[None, None])  # (N, P, O)
        hits: dict[int, Hit] = {}
        for n, i, k in zip(*np.nonzero(cand), strict=True):
            if k in hits:
                continue
            obj = self._pose_part(tf, int(n), int(i))
            depth = penetration(obj, obstacles[k].obj)
            if depth > tolerances.PENETRATION:
                link, other = self.parts[i].link, obstacles[k].name
                hits[int(k)] = Hit(
                    int(n),
                    "collision",
                    (_label(link), other),
                    f"{_label(link)} collides with {other} ({depth * 1000:.1f} mm deep)",
                )
        return list(hits.values())

    def _self(self, tf: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Hit | None:
        if not len(self.self_pairs):
            return None
        a, b = self.self_pairs[:, 0], self.self_pairs[:, 1]
        cand = _overlap(lo[:, a], hi[:, a], lo[:, b], hi[:, b])  # (N, pairs)
        for n, k in zip(*np.nonzero(cand), strict=True):
            i, j = int(a[k]), int(b[k])
            depth = penetration(self._pose_part(tf, int(n), i), self._pose_part(tf, int(n), j))
            if depth > tolerances.PENETRATION:
                la, lb = self.parts[i].link, self.parts[j].link
                return Hit(
                    int(n),
                    "collision",
                    (_label(la), _label(lb)),
                    f"self-collision: {_label(la)} with {_label(lb)} ({depth * 1000:.1f} mm deep)",
                )
        return None

    def _held_world(self, held: Grip, held_tf: np.ndarray, obstacles: Sequence[Solid]) -> list[Hit]:
        """The first collision of the held body with each obstacle."""
        if not obstacles:
            return []
        corners = held.solid.corners
        hlo, hhi = _aabbs(held_tf, corners)
        olo = np.stack([o.aabb()[0] for o in obstacles])
        ohi = np.stack([o.aabb()[1] for o in obstacles])
        cand = _overlap(hlo[:, None], hhi[:, None], olo[None], ohi[None])  # (N, O)
        obj = fcl.CollisionObject(held.solid.geometry, fcl.Transform())
        last = -1
        hits: dict[int, Hit] = {}
        for n, k in zip(*np.nonzero(cand), strict=True):
            if k in hits:
                continue
            if n != last:
                obj.setTransform(fcl.Transform(held_tf[n, :3, :3], held_tf[n, :3, 3]))
                last = n
            depth = penetration(obj, obstacles[k].obj)
            if depth > tolerances.HELD_PENETRATION:
                name, other = held.solid.name, obstacles[k].name
                hits[int(k)] = Hit(
                    int(n),
                    "collision",
                    (f"held {name}", other),
                    f"held {name} collides with {other} ({depth * 1000:.1f} mm deep)",
                )
        return list(hits.values())

    def _pad_ok(self, got: tuple[float, np.ndarray], axis: np.ndarray) -> bool:
        depth, normal = got
        return depth <= tolerances.FINGER_PAD and abs(float(normal @ axis)) >= tolerances.PAD_NORMAL_COS

    def _held_robot(
        self,
        held: Grip,
        held_tf: np.ndarray,
        tf: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        closing: np.ndarray,
    ) -> Hit | None:
        hlo, hhi = _aabbs(held_tf, held.solid.corners)
        cand = _overlap(lo, hi, hlo[:, None], hhi[:, None])  # (N, P)
        obj = fcl.CollisionObject(held.solid.geometry, fcl.Transform())
        last = -1
        name = held.solid.name
        for n, i in zip(*np.nonzero(cand), strict=True):
            if n != last:
                obj.setTransform(fcl.Transform(held_tf[n, :3, :3], held_tf[n, :3, 3]))
                last = n
            got = contact(self._pose_part(tf, int(n), int(i)), obj)
            if got is None:
                continue
            link = self.parts[i].link
            if self.finger[i]:
                if self._pad_ok(got, closing[n]) or got[0] <= tolerances.PENETRATION:
                    continue
                return Hit(
                    int(n),
                    "grasp",
                    (_label(link), f"held {name}"),
                    f"{_label(link)} is {got[0] * 1000:.1f} mm inside held {name} (only the finger pads "
                    f"may touch it, up to {tolerances.FINGER_PAD * 1000:.0f} mm)",
                )
            if got[0] > tolerances.PENETRATION:
                return Hit(
                    int(n),
                    "collision",
                    (_label(link), f"held {name}"),
                    f"{_label(link)} collides with held {name} ({got[0] * 1000:.1f} mm deep)",
                )
        return None

    def _target(
        self,
        target: Grip,
        tf: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        hand: np.ndarray,
        closing: np.ndarray,
    ) -> Hit | None:
        want = target.solid.pose @ target.grasp  # where the grasp frame is at the grasp
        err_pos = np.linalg.norm(hand[:, :3, 3] - want[:3, 3], axis=1)
        cos = (np.einsum("nij,ij->n", hand[:, :3, :3], want[:3, :3]) - 1.0) / 2.0
        at_grasp = (err_pos <= tolerances.GRASP_POSITION) & (
            np.arccos(np.clip(cos, -1, 1)) <= tolerances.GRASP_ANGLE
        )
        tlo, thi = target.solid.aabb()
        cand = _overlap(lo, hi, tlo[None, None], thi[None, None])  # (N, P)
        name = target.solid.name
        for n, i in zip(*np.nonzero(cand), strict=True):
            got = contact(self._pose_part(tf, int(n), int(i)), target.solid.obj)
            if got is None:
                continue
            link = self.parts[i].link
            if self.finger[i] and at_grasp[n] and self._pad_ok(got, closing[n]):
                continue
            if got[0] > tolerances.PENETRATION:
                where = "at the grasp" if at_grasp[n] else f"{err_pos[n] * 1000:.0f} mm from the grasp"
                return Hit(
                    int(n),
                    "collision",
                    (_label(link), name),
                    f"{_label(link)} collides with {name} ({got[0] * 1000:.1f} mm deep, hand {where})",
                )
        return None
