"""A pybullet world built from a scene, and the explicit world state that travels with every request.

State (JSON): ``{"bodies": {name: [x, y, z, yaw]}, "robot": [conf], "held": null | {"body", "grasp"}}``.
``conf`` is the 7 arm joints for the fixed Panda, ``[x, y, yaw, 7 arm joints]`` for the mobile Panda.
:meth:`World.set_state` sets every pose by hand (tens of microseconds) instead of ``saveState`` (ms).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import pybullet as p

from domains.grasps import hand_pose
from domains.panda import FINGER_OPEN, HOME, PLATFORM, TUCK, start_conf
from domains.poses import pose_quat, yaw_quat
from domains.pybullet.chain import LinkChain
from domains.pybullet.collision import PENETRATION_TOL, CollisionChecker, Target
from domains.pybullet.footprint import UprightBox, penetration
from domains.pybullet.robots import robot_spec
from domains.scene import Scene

Conf = list[float]


class World:
    def __init__(self, scene: Scene):
        self.scene = scene
        self.cid = p.connect(p.DIRECT)
        self.spec = robot_spec(scene.robot.kind)
        self.mobile = self.spec.mobile
        self.ids: dict[str, int] = {}
        self.fixed: dict[str, int] = {}
        names: dict[int, str] = {}
        self.floor: int | None = None
        if scene.floor is not None:  # a plane: nothing may reach below the floor the robot stands on
            plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=self.cid)
            self.floor = p.createMultiBody(0, plane, -1, [0, 0, scene.floor.z], physicsClientId=self.cid)
            names[self.floor] = "floor"
        for s in scene.surfaces:
            shape = p.createCollisionShape(
                p.GEOM_BOX, halfExtents=[v / 2 for v in s.size], physicsClientId=self.cid
            )
            pos, q = pose_quat(s.pose)
            uid = p.createMultiBody(0, shape, -1, pos, q, physicsClientId=self.cid)
            self.fixed[s.name] = uid
            names[uid] = s.name
        for b in scene.bodies:
            if b.shape == "box":
                shape = p.createCollisionShape(
                    p.GEOM_BOX, halfExtents=[v / 2 for v in b.size], physicsClientId=self.cid
                )
            else:
                shape = p.createCollisionShape(
                    p.GEOM_CYLINDER, radius=b.size[0] / 2, height=b.size[2], physicsClientId=self.cid
                )
            pos, q = pose_quat(b.pose)
            uid = p.createMultiBody(b.mass, shape, -1, pos, q, physicsClientId=self.cid)
            self.ids[b.name] = uid
            names[uid] = b.name
        base = scene.robot.base
        self.base_z = base[2]
        self._base_pose = (base[0], base[1], base[3])
        # the platform against the surfaces exactly (Bullet under-reports a yawed box corner's depth)
        self._surface_boxes = [
            (
                s.name,
                UprightBox(
                    s.pose[0],
                    s.pose[1],
                    s.pose[3],
                    s.size[0] / 2,
                    s.size[1] / 2,
                    s.pose[2] - s.size[2] / 2,
                    s.pose[2] + s.size[2] / 2,
                ),
            )
            for s in scene.surfaces
        ]
        # the mobile base is loaded free (it is only ever posed, never simulated): Bullet skips contacts
        # between two static objects, so a fixed platform would pass through the counters unnoticed
        self.robot = p.loadURDF(
            self.spec.urdf,
            [base[0], base[1], base[2]],
            yaw_quat(base[3]),
            useFixedBase=not self.mobile,
            flags=p.URDF_USE_SELF_COLLISION,
            physicsClientId=self.cid,
        )
        names[self.robot] = "robot"
        self.arm = list(self.spec.arm_joints)
        info = [p.getJointInfo(self.robot, j, physicsClientId=self.cid) for j in self.arm]
        self.lower = [i[8] for i in info]
        self.upper = [i[9] for i in info]
        for f in self.spec.fingers:
            p.resetJointState(self.robot, f, FINGER_OPEN, physicsClientId=self.cid)
        self.checker = CollisionChecker(
            self.cid,
            self.robot,
            self.spec.hand_links,
            names,
            fingers=self.spec.fingers,
            hand_link=self.spec.hand_link,
            grasp_link=self.spec.grasp_link,
            floor=self.floor,
        )
        for conf in (HOME, TUCK):
            self.set_arm(conf)
            self.checker.allow_current_self_contacts()
        self.set_arm(HOME if not self.mobile else TUCK)
        self._model: Any = None
        self._chain: LinkChain | None = None
        self.held: int | None = None
        self.held_grasp: dict[str, Any] | None = None
        self.target: Target | None = None

    def model(self) -> Any:
        """The family's pure-Python DomainModel of this scene (cached)."""
        if self._model is None:
            from domains.registry import make_model

            self._model = make_model(self.scene)
        return self._model

    def chain(self) -> LinkChain:
        """The robot's forward kinematics and link boxes for the broad phase (built on first use)."""
        if self._chain is None:
            self._chain = LinkChain(self.cid, self.robot, self.spec.urdf, self.arm, self.mobile, self.base_z)
        return self._chain

    # ------------------------------------------------------------ configuration

    @property
    def dof(self) -> int:
        return 10 if self.mobile else 7

    def initial_conf(self) -> Conf:
        return start_conf(self.scene.robot.kind, self.scene.robot.base)

    def set_arm(self, q: Sequence[float]) -> None:
        p.resetJointStatesMultiDof(self.robot, self.arm, [[float(v)] for v in q], physicsClientId=self.cid)

    def set_base(self, x: float, y: float, yaw: float) -> None:
        self._base_pose = (x, y, yaw)
        p.resetBasePositionAndOrientation(
            self.robot, [x, y, self.base_z], yaw_quat(yaw), physicsClientId=self.cid
        )

    def set_conf(self, conf: Sequence[float], follow: bool = True) -> None:
        """Set the robot and (``follow``) move the held body with the hand."""
        if self.mobile:
            self.set_base(conf[0], conf[1], conf[2])
            self.set_arm(conf[3:])
        else:
            self.set_arm(conf)
        if follow and self.held is not None:
            self._follow()

    def hand_pose(self) -> tuple[tuple, tuple]:
        s = p.getLinkState(
            self.robot, self.spec.grasp_link, computeForwardKinematics=True, physicsClientId=self.cid
        )
        return tuple(s[4]), tuple(s[5])

    def _follow(self) -> None:
        hp, hq = self.hand_pose()
        pos, q = p.multiplyTransforms(hp, hq, *self._hand_to_body, physicsClientId=self.cid)
        p.resetBasePositionAndOrientation(self.held, pos, q, physicsClientId=self.cid)
        self._fresh_contacts(self.held)

    def _fresh_contacts(self, uid: int) -> None:
        """Drop Bullet's cached contacts of a body that was just put somewhere (re-adding it to the broad
        phase with its filter, that of every movable body: group 1, mask all). Bullet keeps a pair's contact
        points between detections and only refreshes them; a body teleported while touching another (a held
        body within its tolerance of a neighbour, a target under the fingers) could then report a stale
        point centimetres deep: 6 of 12,861 states of IK paths changed verdict with the state checked just
        before them. Movable bodies have mass (domains/scene.py), so Bullet filters them as dynamic."""
        p.setCollisionFilterGroupMask(uid, -1, 1, -1, physicsClientId=self.cid)

    def held_in_grasp(self) -> tuple[Any, Any]:
        """(position, quaternion) of the held body in the grasp frame."""
        return self._hand_to_body

    def held_body_pose(self) -> list[float]:
        """[x, y, z, yaw] of the held body (after set_conf)."""
        pos, q = p.getBasePositionAndOrientation(self.held, physicsClientId=self.cid)
        yaw = math.atan2(2 * (q[3] * q[2] + q[0] * q[1]), 1 - 2 * (q[1] ** 2 + q[2] ** 2))
        return [pos[0], pos[1], pos[2], yaw]

    def body_orientation(self, name: str) -> tuple:
        return p.getBasePositionAndOrientation(self.ids[name], physicsClientId=self.cid)

    # ------------------------------------------------------------ state

    def set_body_pose(self, name: str, pose: Sequence[float]) -> None:
        pos, q = pose_quat(pose)
        p.resetBasePositionAndOrientation(self.ids[name], pos, q, physicsClientId=self.cid)
        self._fresh_contacts(self.ids[name])

    def set_target(self, name: str, pose: Sequence[float], grasp: dict[str, Any]) -> None:
        """``name`` rests at ``pose`` while the hand approaches or leaves its ``grasp``: an obstacle that only
        the finger pads may touch, and only with the hand at the grasp. Nothing is held."""
        self.attach(None)
        self.set_body_pose(name, pose)
        gp, gq = hand_pose(pose, grasp)
        self.target = Target(self.ids[name], tuple(gp), tuple(gq))

    def attach(self, name: str | None, grasp: dict[str, Any] | None = None) -> None:
        self.target = None
        self.held = self.ids[name] if name else None
        self.held_grasp = grasp if name else None
        if name:
            t = grasp["tf"]
            self._hand_to_body = p.invertTransform(t[:3], t[3:], physicsClientId=self.cid)

    def set_state(self, state: dict[str, Any]) -> None:
        for name, pose in state["bodies"].items():
            self.set_body_pose(name, pose)
        held = state.get("held")
        self.attach(held["body"] if held else None, held["grasp"] if held else None)
        self.set_conf(state["robot"])

    def blockers(self, exclude: Sequence[str] = ()) -> list[str]:
        """The movable bodies the robot or the held body penetrates in the current configuration."""
        skip = {self.ids[n] for n in exclude if n in self.ids} | (
            {self.held} if self.held is not None else set()
        )
        movers = [self.robot] + ([self.held] if self.held is not None else [])
        hit = self.checker.touching(movers, [uid for uid in self.ids.values() if uid not in skip])
        return sorted(self.checker.names[uid] for uid in hit)

    def collision(self, ignore: Sequence[str] = (), platform: bool = True) -> str | None:
        """None when the robot (and what it holds) is free where it stands, else what it hits: first the
        platform against the surfaces (``platform``; False: the caller has asked :meth:`platform_hit`),
        then Bullet."""
        ign = frozenset(self.ids[n] for n in ignore)
        if self.mobile and platform:
            hit = self.platform_hit(*self._base_pose)
            if hit is not None:
                return hit
        return self.checker.collision(self.held, ign, self.target)

    def platform_hit(self, x: float, y: float, yaw: float) -> str | None:
        """The first rule of :meth:`collision` for the base at (x, y, yaw), without posing anything: the
        platform's exact upright box against the fixed surfaces'."""
        lx, ly, lz = PLATFORM
        platform = UprightBox(x, y, yaw, lx / 2, ly / 2, self.base_z, self.base_z + lz)
        for name, box in self._surface_boxes:
            if penetration(platform, box) > PENETRATION_TOL:
                self.checker.last_other, self.checker.last_link = self.fixed[name], -1
                return f"robot link -1 collides with {name}"
        return None

    def last_blocker(self) -> str | None:
        """The movable body the last collision reported by :meth:`collision` was with (None: a fixed object,
        the floor, the robot itself)."""
        other = self.checker.last_other
        return next((n for n, uid in self.ids.items() if uid == other), None) if other is not None else None

    def close(self) -> None:
        if self.cid is not None and p.isConnected(self.cid):
            p.disconnect(self.cid)
        self.cid = None
