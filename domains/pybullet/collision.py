"""Contact-based collision checking: one ``performCollisionDetection`` then ``getContactPoints`` per
moving body (robot, held body). Measured about twice as fast as per-obstacle ``getClosestPoints`` and flat
as obstacles grow. Self-collision comes from loading with ``URDF_USE_SELF_COLLISION``; pairs of links
that touch in the home and tucked configurations (link6/hand) and pairs within the hand assembly are allowed.

Contact with the body in the hand, or with the body about to be grasped (``Target``), is excused only for
the finger pads: a finger link, no deeper than ``FINGER_PAD``, pushing along the fingers' closing axis, and
for the target only while the grasp frame is within the grasp tolerance of its grasp. The palm, the wrist
and everything else treat both bodies as ordinary obstacles.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import pybullet as p

# metres; deeper contact counts as a collision (resting contact does not). Half the validator's 1 mm: Bullet
# under-reports edge-edge box depths (measured 0.98 mm where the exact SAT depth is 1.18 mm, a mobile
# base grazing a counter's corner in cook-3), so the planner keeps a margin below what an executor accepts
PENETRATION_TOL = 0.5e-3
# a held body at its grasp waypoint rests where it stood, up to the IK residual (<= 1 mm, 0.01 rad)
HELD_TOL = 2.5e-3
FINGER_PAD = 3e-3  # how deep a finger pad may press into the body it grasps
PAD_NORMAL_COS = 0.7  # a pad contact pushes along the closing axis (within about 45 degrees)
GRASP_POS_TOL = 5e-3  # the hand is "at the grasp" of a target body this close ...
GRASP_ANG_TOL = 0.05  # ... and turned at most this much


@dataclass(frozen=True)
class Target:
    """A body resting where it is while the hand approaches (or leaves) its grasp: ``grasp_pos/quat`` is
    the world pose of the grasp frame at the grasp."""

    uid: int
    grasp_pos: tuple[float, float, float]
    grasp_quat: tuple[float, float, float, float]


def _angle(q1: Iterable[float], q2: Iterable[float]) -> float:
    d = abs(sum(a * b for a, b in zip(q1, q2, strict=True)))
    return 2 * math.acos(min(1.0, d))


class CollisionChecker:
    def __init__(
        self,
        client: int,
        robot: int,
        hand_links: Iterable[int],
        names: dict[int, str],
        fingers: Iterable[int] = (),
        hand_link: int = -1,
        grasp_link: int = -1,
        floor: int | None = None,
        root_link: int = -1,
    ):
        self.client = client
        self.robot = robot
        self.hand_links = frozenset(hand_links)
        self.fingers = frozenset(fingers)
        self.hand_link = hand_link
        self.grasp_link = grasp_link
        self.floor = floor
        self.root_link = root_link
        self.names = names
        self.last_other: int | None = None  # the object the last reported collision was with (None: self)
        self.last_link: int | None = None  # the robot's link in it (None: the held body's collision)
        self.allowed_self: set[tuple[int, int]] = set()
        for a in self.hand_links:
            for b in self.hand_links:
                self.allowed_self.add((min(a, b), max(a, b)))

    def allow_current_self_contacts(self) -> None:
        """Record the self-contacts of the current configuration as allowed (call at home/tuck)."""
        p.performCollisionDetection(physicsClientId=self.client)
        for c in p.getContactPoints(bodyA=self.robot, bodyB=self.robot, physicsClientId=self.client):
            if c[8] < -PENETRATION_TOL:
                self.allowed_self.add((min(c[3], c[4]), max(c[3], c[4])))

    def _name(self, body: int, link: int) -> str:
        base = self.names.get(body, f"body#{body}")
        return base if body != self.robot else f"robot link {link}"

    def touching(self, movers: Iterable[int], candidates: Iterable[int]) -> set[int]:
        """Which ``candidates`` the ``movers`` (robot, held body) penetrate now: the blockers of a failure."""
        cid = self.client
        wanted = set(candidates)
        p.performCollisionDetection(physicsClientId=cid)
        out: set[int] = set()
        for m in movers:
            for c in p.getContactPoints(bodyA=m, physicsClientId=cid):
                other = c[2] if c[1] == m else c[1]
                if other in wanted and c[8] < -PENETRATION_TOL:
                    out.add(other)
        return out

    def _pad_contact(self, link: int, depth: float, normal: tuple[float, float, float]) -> bool:
        """A finger pushing no deeper than FINGER_PAD along the closing axis (the hand's y axis)."""
        if link not in self.fingers or depth > FINGER_PAD:
            return False
        q = p.getLinkState(
            self.robot, self.hand_link, computeForwardKinematics=True, physicsClientId=self.client
        )[5]
        y_axis = p.getMatrixFromQuaternion(q)[1::3]
        return abs(sum(a * b for a, b in zip(y_axis, normal, strict=True))) >= PAD_NORMAL_COS

    def _at_grasp(self, target: Target) -> bool:
        s = p.getLinkState(
            self.robot, self.grasp_link, computeForwardKinematics=True, physicsClientId=self.client
        )
        return (
            math.dist(s[4], target.grasp_pos) <= GRASP_POS_TOL
            and _angle(s[5], target.grasp_quat) <= GRASP_ANG_TOL
        )

    def collision(
        self, held: int | None = None, ignore: frozenset[int] = frozenset(), target: Target | None = None
    ) -> str | None:
        """None when the robot (and the held body) is collision-free, else a short description."""
        cid = self.client
        self.last_other = self.last_link = None
        p.performCollisionDetection(physicsClientId=cid)
        for c in p.getContactPoints(bodyA=self.robot, physicsClientId=cid):
            if c[8] >= -PENETRATION_TOL:
                continue
            a, b, la, lb = c[1], c[2], c[3], c[4]
            if a != self.robot:  # normalise so the robot is side A
                a, b, la, lb = b, a, lb, la
            if b == self.robot:
                if (min(la, lb), max(la, lb)) in self.allowed_self:
                    continue
                self.last_link = la
                return f"self-collision between robot links {la} and {lb}"
            if b in ignore or (b == self.floor and la == self.root_link):
                continue  # the base stands on the floor
            if b == held and self._pad_contact(la, -c[8], c[7]):
                continue
            if (
                target is not None
                and b == target.uid
                and self._pad_contact(la, -c[8], c[7])
                and self._at_grasp(target)
            ):
                continue
            self.last_other, self.last_link = b, la
            return f"robot link {la} collides with {self._name(b, lb)}"
        if held is not None:
            for c in p.getContactPoints(bodyA=held, physicsClientId=cid):
                if c[8] >= -HELD_TOL:
                    continue
                other = c[2] if c[1] == held else c[1]
                if other == self.robot or other in ignore:
                    continue  # robot vs held body was handled above
                self.last_other = other
                return f"held {self._name(held, -1)} collides with {self._name(other, -1)}"
        return None
