"""Contact-based collision checking: one ``performCollisionDetection`` then ``getContactPoints`` per
moving body (robot, held body). Measured about twice as fast as per-obstacle ``getClosestPoints`` and flat
as obstacles grow. Self-collision comes from loading with ``URDF_USE_SELF_COLLISION``; pairs of links
that touch in the home and tucked configurations (link6/hand) and hand/finger pairs are allowed.
"""

from __future__ import annotations

from collections.abc import Iterable

import pybullet as p

PENETRATION_TOL = 1e-3  # metres; deeper contact counts as a collision (resting contact does not)
# a held body at its grasp waypoint rests where it stood, up to the IK residual (<= 1 mm, 0.01 rad)
HELD_TOL = 2.5e-3


class CollisionChecker:
    def __init__(self, client: int, robot: int, hand_links: Iterable[int], names: dict[int, str]):
        self.client = client
        self.robot = robot
        self.hand_links = frozenset(hand_links)
        self.names = names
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

    def collision(self, held: int | None = None, ignore: frozenset[int] = frozenset()) -> str | None:
        """None when the robot (and the held body) is collision-free, else a short description."""
        cid = self.client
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
                return f"self-collision between robot links {la} and {lb}"
            if b in ignore:
                continue
            if b == held and la in self.hand_links:
                continue
            return f"robot link {la} collides with {self._name(b, lb)}"
        if held is not None:
            for c in p.getContactPoints(bodyA=held, physicsClientId=cid):
                if c[8] >= -HELD_TOL:
                    continue
                other = c[2] if c[1] == held else c[1]
                if other == self.robot or other in ignore:
                    continue  # robot vs held body was handled above
                return f"held {self._name(held, -1)} collides with {self._name(other, -1)}"
        return None
