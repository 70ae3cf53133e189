"""kitchen: a Kuka iiwa washes blocks in a sink and cooks them on a stove; a pybullet domain package.

Values: a block is ``{"name", "size": [x, y, z]}``, a region ``{"center": [x, y], "size": [x, y], "top": z}``
(a slab whose top face bodies stand on), a pose ``[x, y, z, yaw]``, a configuration the 7 joint angles, a
grasp ``{"yaw": a}`` (the flange straight above the block's top face, turned by ``a``; the gripper holds
by suction), a trajectory ``{"path": [q, ...]}``. The IK and motion streams are ``:fluents`` streams: they get
the blocks' current poses and plan around them (RRT-Connect from OMPL). See README.md.
"""

from __future__ import annotations

import itertools
import math
import os
import random
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import pybullet as p
import pybullet_data

from domains.package import Failure, Output

DOMAIN_PDDL = "domain.pddl"
STREAM_PDDL = "stream.pddl"
DECISIONS = {"sample-pose": "continuous", "sample-grasp": "discrete"}
EXAMPLE = ("problems/cook2.pddl", "problems/cook2.json")

KUKA = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")
FLANGE = 6  # lbr_iiwa_link_7
SLAB = 0.02  # thickness of a region's surface
APPROACH = 0.1  # the hand comes down onto the block from this high above its grasp
STEP = 0.05  # radians between checked states along a path
MARGIN = 0.005  # placed blocks keep this far apart
READY = (0.0, 0.4, 0.0, -1.6, 0.0, 1.1, 0.0)  # elbow up, the flange over the table: the first IK seed


class Kitchen:
    """The pybullet world of one problem: the arm, the surfaces, one box per block."""

    def __init__(self, values: dict[str, Any]) -> None:
        self.cid = p.connect(p.DIRECT)
        self.robot = p.loadURDF(KUKA, useFixedBase=True, physicsClientId=self.cid)
        joints = [p.getJointInfo(self.robot, j, physicsClientId=self.cid) for j in range(7)]
        self.lower = [j[8] for j in joints]
        self.upper = [j[9] for j in joints]
        self.fixed: list[int] = []
        self.blocks: dict[str, int] = {}
        self.sizes: dict[str, list[float]] = {}
        for value in values.values():
            if isinstance(value, dict) and {"center", "size", "top"} <= set(value):
                half = [value["size"][0] / 2, value["size"][1] / 2, SLAB / 2]
                shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=self.cid)
                pos = [value["center"][0], value["center"][1], value["top"] - SLAB / 2]
                self.fixed.append(p.createMultiBody(0, shape, -1, pos, physicsClientId=self.cid))
            elif isinstance(value, dict) and {"name", "size"} <= set(value):
                shape = p.createCollisionShape(
                    p.GEOM_BOX, halfExtents=[s / 2 for s in value["size"]], physicsClientId=self.cid
                )
                body = p.createMultiBody(
                    0, shape, -1, [0, 0, -10 - len(self.blocks)], physicsClientId=self.cid
                )
                self.blocks[value["name"]] = body
                self.sizes[value["name"]] = list(value["size"])

    def close(self) -> None:
        p.disconnect(self.cid)

    # ---- state --------------------------------------------------------------------------------------
    def set_conf(self, q: Sequence[float]) -> None:
        for j, v in enumerate(q):
            p.resetJointState(self.robot, j, float(v), physicsClientId=self.cid)

    def set_pose(self, name: str, pose: Sequence[float]) -> None:
        quat = p.getQuaternionFromEuler([0, 0, pose[3]])
        p.resetBasePositionAndOrientation(self.blocks[name], pose[:3], quat, physicsClientId=self.cid)

    def arrange(self, fluents: Sequence[Sequence[Any]], moving: str | None = None) -> None:
        """Blocks where the fluents say; the others (and ``moving``) out of the way."""
        for i, body in enumerate(self.blocks.values()):
            p.resetBasePositionAndOrientation(body, [0, 0, -10 - i], [0, 0, 0, 1], physicsClientId=self.cid)
        for fact in fluents:
            if fact[0] == "atpose" and fact[1]["name"] != moving:
                self.set_pose(fact[1]["name"], fact[2])

    def flange(
        self, name: str, pose: Sequence[float], grasp: dict[str, Any], lift: float = 0.0
    ) -> tuple[list[float], tuple]:
        """The flange's pose for ``grasp`` of block ``name`` at ``pose`` (``lift`` metres higher): on the
        middle of its top face, pointing down, turned by the grasp's yaw."""
        pos = [pose[0], pose[1], pose[2] + self.sizes[name][2] / 2 + lift]
        return pos, p.getQuaternionFromEuler([math.pi, 0, pose[3] + grasp["yaw"]])

    def hold(self, name: str, grasp: dict[str, Any]) -> None:
        """Put the held block under the flange (call after set_conf): the inverse of :meth:`flange`."""
        state = p.getLinkState(self.robot, FLANGE, computeForwardKinematics=True, physicsClientId=self.cid)
        rot = np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        centre = np.array(state[4]) + rot @ np.array([0.0, 0.0, self.sizes[name][2] / 2])  # z points down
        yaw = math.atan2(rot[1, 0], rot[0, 0]) - grasp["yaw"]
        quat = p.getQuaternionFromEuler([0, 0, yaw])
        p.resetBasePositionAndOrientation(self.blocks[name], centre.tolist(), quat, physicsClientId=self.cid)

    def collides(
        self, q: Sequence[float], held: tuple[str, dict[str, Any]] | None = None, ignore: str | None = None
    ) -> str | None:
        """What the arm (and the block it holds) runs into at ``q``, or None."""
        self.set_conf(q)
        if held is not None:
            self.hold(*held)
        others = [(n, b) for n, b in self.blocks.items() if n not in (ignore, held[0] if held else None)]
        for name, body in [*(("surface", f) for f in self.fixed), *others]:
            if p.getClosestPoints(self.robot, body, 0.0, physicsClientId=self.cid):
                return name
            if held is not None and p.getClosestPoints(
                self.blocks[held[0]], body, -0.002, physicsClientId=self.cid
            ):
                return name
        return None

    # ---- kinematics and motion ----------------------------------------------------------------------
    def ik(self, pos: Sequence[float], orn: Sequence[float], seed: Sequence[float]) -> list[float] | None:
        """Joint angles that put the flange at (pos, orn), within the joint limits, or None. The
        null-space solve (limits, rest pose) picks the posture; plain solves from it remove its residual."""
        ranges = [u - lo for lo, u in zip(self.lower, self.upper, strict=True)]
        self.set_conf(seed)
        q = p.calculateInverseKinematics(
            self.robot,
            FLANGE,
            pos,
            orn,
            lowerLimits=self.lower,
            upperLimits=self.upper,
            jointRanges=ranges,
            restPoses=list(seed),
            maxNumIterations=200,
            physicsClientId=self.cid,
        )
        for _ in range(4):
            self.set_conf(q[:7])
            q = p.calculateInverseKinematics(
                self.robot,
                FLANGE,
                pos,
                orn,
                maxNumIterations=200,
                residualThreshold=1e-6,
                physicsClientId=self.cid,
            )
        self.set_conf(q[:7])
        state = p.getLinkState(self.robot, FLANGE, computeForwardKinematics=True, physicsClientId=self.cid)
        turn = 2 * math.acos(min(1.0, abs(sum(a * b for a, b in zip(state[5], orn, strict=True)))))
        q = [float(v) for v in q[:7]]
        within = all(lo - 1e-6 <= v <= u + 1e-6 for v, lo, u in zip(q, self.lower, self.upper, strict=True))
        return q if within and math.dist(state[4], pos) < 1e-3 and turn < 0.01 else None

    def free_path(self, path: Sequence[Sequence[float]], held=None, ignore=None) -> str | None:
        for a, b in itertools.pairwise(path):
            n = max(1, math.ceil(max(abs(x - y) for x, y in zip(a, b, strict=True)) / STEP))
            for i in range(n + 1):
                hit = self.collides([x + (y - x) * i / n for x, y in zip(a, b, strict=True)], held, ignore)
                if hit:
                    return hit
        return None

    def plan(
        self, q1: Sequence[float], q2: Sequence[float], held=None, seed: int = 0
    ) -> list[list[float]] | None:
        """A collision-free joint path from q1 to q2: straight if possible, else RRT-Connect."""
        if self.free_path([q1, q2], held) is None:
            return [list(q1), list(q2)]
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        space = ob.RealVectorStateSpace(7)
        bounds = ob.RealVectorBounds(7)
        for i in range(7):
            bounds.setLow(i, self.lower[i])
            bounds.setHigh(i, self.upper[i])
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        si.setStateValidityChecker(lambda s: self.collides([s[i] for i in range(7)], held) is None)
        si.setStateValidityCheckingResolution(STEP / space.getMaximumExtent())
        si.setup()
        ou.RNG.setSeed(seed % (2**31 - 1) + 1)
        pdef = ob.ProblemDefinition(si)
        start, goal = space.allocState(), space.allocState()
        for i in range(7):
            start[i], goal[i] = float(q1[i]), float(q2[i])
        pdef.setStartAndGoalStates(start, goal)
        planner = og.RRTConnect(si)
        planner.setProblemDefinition(pdef)
        planner.setup()
        planner.solve(2.0)
        if not pdef.hasExactSolution():
            return None
        sol = pdef.getSolutionPath()
        path = [[sol.getState(k)[i] for i in range(7)] for k in range(sol.getStateCount())]
        return path if self.free_path(path, held) is None else None


def make_world(values: dict[str, Any]) -> Kitchen:
    return Kitchen(values)


def close_world(world: Kitchen) -> None:
    world.close()


# ---- streams ----------------------------------------------------------------------------------------
def sample_pose(block: dict[str, Any], region: dict[str, Any]) -> Iterator[tuple[list[float]]]:
    (cx, cy), (sx, sy) = region["center"], region["size"]
    bx, by, bz = block["size"]
    if bx > sx or by > sy:
        raise Failure(f"{block['name']} does not fit on the region", certain=True)
    while True:
        x = random.uniform(cx - (sx - bx) / 2, cx + (sx - bx) / 2)
        y = random.uniform(cy - (sy - by) / 2, cy + (sy - by) / 2)
        yield ([round(x, 4), round(y, 4), round(region["top"] + bz / 2, 4), 0.0],)


def sample_grasp(block: dict[str, Any]) -> Iterator[tuple[dict[str, float]]]:
    for k in range(4):
        yield ({"yaw": round(k * math.pi / 2, 6)},)


def _approach_hit(
    world: Kitchen, block: dict[str, Any], grasp: dict[str, Any], path: list[list[float]]
) -> str | None:
    """Coming down, the block stands where it is (only the hand may touch it); going up, it is in the hand."""
    return world.free_path(path[:2], ignore=block["name"]) or world.free_path(
        path[1:], (block["name"], grasp)
    )


def inverse_kinematics(block, pose, grasp, *, world: Kitchen, fluents, seed, verify=None) -> Any:
    world.arrange(fluents, moving=block["name"])
    world.set_pose(block["name"], pose)
    if (
        verify is not None
    ):  # is the approach of an earlier answer still free with the blocks where they are now?
        return _approach_hit(world, block, grasp, verify[1]["path"]) is None
    return _ik(world, block, pose, grasp, seed)


def _ik(world: Kitchen, block, pose, grasp, seed) -> Iterator[Any]:
    rng = random.Random(seed)
    above = world.flange(block["name"], pose, grasp, APPROACH)
    at = world.flange(block["name"], pose, grasp)
    hit = None
    for attempt in range(3):
        start = READY if attempt == 0 else [v + rng.uniform(-0.5, 0.5) for v in READY]
        q_above = world.ik(*above, start)
        q_at = world.ik(*at, q_above) if q_above is not None else None
        if q_at is None:
            continue
        path = [q_above, q_at, q_above]
        hit = _approach_hit(world, block, grasp, path)
        if hit is None:
            yield Output((q_above, {"path": path}), cost=_length(path))
            return
    if hit is not None:
        raise Failure(
            f"the approach to {block['name']} runs into {hit}", blockers=[hit] if hit in world.blocks else []
        )
    raise Failure(f"no arm configuration reaches {block['name']} at {pose[:3]}")


def _motion(world: Kitchen, q1, q2, fluents, held, seed, verify) -> Any:
    world.arrange(fluents, moving=held[0] if held else None)
    if verify is not None:
        return world.free_path(verify[0]["path"], held) is None
    return _planned(world, q1, q2, held, seed)


def _planned(world: Kitchen, q1, q2, held, seed) -> Iterator[Any]:
    path = world.plan(q1, q2, held, seed)
    if path is None:
        raise Failure("RRT-Connect found no collision-free path in 2 s")
    yield Output(({"path": [[round(v, 6) for v in q] for q in path]},), cost=_length(path))


def plan_free_motion(q1, q2, *, world: Kitchen, fluents, seed, verify=None) -> Any:
    return _motion(world, q1, q2, fluents, None, seed, verify)


def plan_holding_motion(q1, q2, block, grasp, *, world: Kitchen, fluents, seed, verify=None) -> Any:
    return _motion(world, q1, q2, fluents, (block["name"], grasp), seed, verify)


def test_cfree(block1, pose1, block2, pose2) -> bool:
    """Axis-aligned footprints (poses keep yaw 0) at least MARGIN apart."""
    gap_x = abs(pose1[0] - pose2[0]) - (block1["size"][0] + block2["size"][0]) / 2
    gap_y = abs(pose1[1] - pose2[1]) - (block1["size"][1] + block2["size"][1]) / 2
    return max(gap_x, gap_y) >= MARGIN


def _length(path: Sequence[Sequence[float]]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(path))


STREAMS = {
    "sample-pose": sample_pose,
    "sample-grasp": sample_grasp,
    "inverse-kinematics": inverse_kinematics,
    "plan-free-motion": plan_free_motion,
    "plan-holding-motion": plan_holding_motion,
    "test-cfree": test_cfree,
}


def validate(plan: dict[str, Any]) -> list[str]:
    """Replays the plan's trajectories in a fresh world: every motion and every approach free of collisions
    with the blocks where they stand at that moment, starting where the previous one ended."""
    values = plan["scene"]["values"]
    world = Kitchen(values)
    try:
        where = {
            v["name"]: values[f"p{v['name']}"]
            for v in values.values()
            if isinstance(v, dict) and "name" in v and f"p{v['name']}" in values
        }
        held: tuple[str, dict[str, Any]] | None = None
        conf = list(values.get("q0", READY))
        problems = []
        for i, action in enumerate(plan["actions"]):
            name, v = action["name"], action["values"]
            world.arrange([("atpose", {"name": b}, pose) for b, pose in where.items()])
            path = v["t"]["path"] if isinstance(v.get("t"), dict) else None
            if path is not None and math.dist(path[0], conf) > 1e-4:
                problems.append(
                    f"action {i} ({name}): starts {math.dist(path[0], conf):.4f} rad away from the arm"
                )
            if name in ("move_free", "move_holding"):
                hit = world.free_path(path, held)
                if hit:
                    problems.append(f"action {i} ({name}): the arm runs into {hit}")
                conf = list(path[-1])
            elif name in ("pick", "place"):
                block = v["o"]["name"]
                if name == "pick":
                    where.pop(block, None)
                world.arrange([("atpose", {"name": b}, pose) for b, pose in where.items()])
                world.set_pose(block, v["p"])
                hit = _approach_hit(world, v["o"], v["g"], path)
                if hit:
                    problems.append(f"action {i} ({name} {block}): the approach runs into {hit}")
                held = (block, v["g"]) if name == "pick" else None
                if name == "place":
                    where[block] = v["p"]
                conf = list(path[-1])
        return problems
    finally:
        world.close()
