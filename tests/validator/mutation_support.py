"""Faults injected into real plan files (tests/validator/fixtures, planned by the real planner).

Each :class:`Mutation` breaks one thing a robot would suffer from and names the issue the validator must
report: its kind, the action (index in the mutated plan; None for the goal) and the objects involved.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

FIXTURES = Path(__file__).resolve().parent / "fixtures"
# a waypoint that sends the hand 40 cm below the floor behind the robot, clear of everything else
BELOW_FLOOR = [-0.798, 1.719, 0.31, -1.612, 0.0, 2.771, 0.785]
# a waypoint on the way to which the wrist (link7) folds into the forearm (link5)
SELF_COLLIDING = [1.06, 1.088, -0.414, -0.8, 2.195, 0.379, 2.029]

Plan = dict[str, Any]


@cache
def _fixture(name: str) -> str:
    return (FIXTURES / name).read_text()


def fixture(name: str) -> Plan:
    return json.loads(_fixture(name))


def _set_traj(action: dict, traj: list[list[float]]) -> None:
    """Change a trajectory consistently (the file's values.t.path says the same)."""
    action["trajectory"] = traj
    if isinstance(action["values"].get("t"), dict):
        action["values"]["t"]["path"] = copy.deepcopy(traj)


def _insert(plan: Plan, index: int, conf: list[float], at: int = 1) -> Plan:
    a = plan["actions"][index]
    traj = copy.deepcopy(a["trajectory"])
    traj.insert(at, list(conf))
    _set_traj(a, traj)
    return plan


def _quat_z(q: list[float], angle: float) -> list[float]:
    """q rotated by ``angle`` about its own z axis ([x, y, z, w])."""
    x, y, z, w = q
    s, c = math.sin(angle / 2), math.cos(angle / 2)
    return [x * c + y * s, y * c - x * s, z * c + w * s, w * c - z * s]


def _lower_hand(plan: Plan, pick: int, dz: float) -> Plan:
    """The pick's grasp waypoint replaced by one with the hand ``dz`` lower (numerical IK on the
    validator's own kinematics), so the palm comes down into the body."""
    from services.validator.replay import robot_model
    from services.validator.robot import GRASP_FRAME

    a = plan["actions"][pick]
    gi = a["grasp_index"]
    robot = robot_model(plan["scene"]["robot"]["kind"])
    base = tuple(plan["scene"]["robot"]["base"])
    q = np.asarray(a["trajectory"][gi], float)
    goal = robot.forward(q[None], base)[GRASP_FRAME][0].copy()
    goal[2, 3] -= dz
    for _ in range(30):  # damped least squares on position and orientation
        t = robot.forward(q[None], base)[GRASP_FRAME][0]
        err = np.concatenate(
            [goal[:3, 3] - t[:3, 3], 0.5 * np.cross(t[:3, :3], goal[:3, :3], axis=0).sum(axis=1)]
        )
        if np.linalg.norm(err) < 1e-6:
            break
        jac = np.zeros((6, len(q)))
        for j in range(len(q)):
            dq = q.copy()
            dq[j] += 1e-6
            tj = robot.forward(dq[None], base)[GRASP_FRAME][0]
            jac[:3, j] = (tj[:3, 3] - t[:3, 3]) / 1e-6
            jac[3:, j] = 0.5 * np.cross(t[:3, :3], tj[:3, :3], axis=0).sum(axis=1) / 1e-6
        q = q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(6), err)
    traj = copy.deepcopy(a["trajectory"])
    traj[gi] = [round(float(v), 6) for v in q]
    _set_traj(a, traj)
    return plan


def _joint_past_limit(p: Plan) -> Plan:
    mid = copy.deepcopy(p["actions"][0]["trajectory"][-1])
    mid[6] = 4.5  # panda_joint7's limit is 2.9671
    return _insert(p, 0, mid)


def _waypoint_jump(p: Plan) -> Plan:
    a = p["actions"][2]  # move_holding: its last waypoint moved 0.5 rad, the next action starts elsewhere
    traj = copy.deepcopy(a["trajectory"])
    traj[-1][0] += 0.5
    _set_traj(a, traj)
    return p


def _grasp_shifted(p: Plan, index: int, dx: float) -> Plan:
    g = copy.deepcopy(p["actions"][index]["values"]["g"])
    g["tf"][0] += dx
    p["actions"][index]["values"]["g"] = g
    return p


def _grasp_rotated(p: Plan, index: int) -> Plan:
    g = copy.deepcopy(p["actions"][index]["values"]["g"])
    g["tf"][3:] = _quat_z(g["tf"][3:], math.pi / 2)
    p["actions"][index]["values"]["g"] = g
    return p


def _place_z(p: Plan, index: int, dz: float) -> Plan:
    v = p["actions"][index]["values"]
    v["p"] = [v["p"][0], v["p"][1], v["p"][2] + dz, v["p"][3]]
    return p


def _region_moved(p: Plan) -> Plan:
    for r in p["scene"]["regions"]:
        if r["name"] == "region2":  # the same table, its region slid off where the bodies are placed
            r["center"] = [r["center"][0] + 0.25, r["center"][1]]
    return p


def _placed_on_another(p: Plan) -> Plan:
    p["actions"][7]["values"]["p"] = list(p["actions"][3]["values"]["p"])  # body2 where body3 stands
    return p


def _arm_through_table(p: Plan) -> Plan:
    mid = copy.deepcopy(p["actions"][0]["trajectory"][-1])
    mid[1] += 0.9  # shoulder forward and down, through region1's slab
    return _insert(p, 0, mid)


def _arm_through_blocker(p: Plan) -> Plan:
    # body1's grasp configuration while body2 and body3 still stand around it
    pick1 = p["actions"][9]
    return _insert(p, 0, pick1["trajectory"][pick1["grasp_index"]])


def _drop_action(p: Plan, index: int) -> Plan:
    del p["actions"][index]
    return p


def _drop_where(p: Plan, test: Callable[[int, dict], bool]) -> Plan:
    p["actions"] = [a for k, a in enumerate(p["actions"]) if not test(k, a)]
    return p


def _base_through_counter(p: Plan) -> Plan:
    counter = next(s for s in p["scene"]["surfaces"] if s["name"] == "table_counter")
    first = p["actions"][0]
    mid = copy.deepcopy(first["trajectory"][-1])
    mid[0], mid[1] = counter["pose"][0], counter["pose"][1]
    return _insert(p, 0, mid)


def _self_collision(p: Plan) -> Plan:
    return _insert(p, 0, SELF_COLLIDING)


@dataclass(frozen=True)
class Mutation:
    name: str
    fixture: str
    apply: Callable[[Plan], Plan]
    kind: str
    action: int | None  # in the mutated plan; None: the goal
    objects: tuple[str, ...]  # each must appear in the objects (as a substring)

    def plan(self) -> Plan:
        return self.apply(fixture(self.fixture))


T3, COOK, REGRASP = "transport3.json", "cook1.json", "regrasp.json"
MUTATIONS = [
    Mutation("joint past its limit", T3, _joint_past_limit, "joint-limit", 0, ("panda_joint7",)),
    Mutation(
        "waypoint jump", T3, _waypoint_jump, "continuity", 3, ("panda_joint1", "previous configuration")
    ),
    Mutation(
        "palm inside the target",
        T3,
        lambda p: _lower_hand(p, 9, 0.036),
        "collision",
        9,
        ("panda_hand", "body1"),
    ),
    Mutation(
        "held body offset during a holding motion",
        T3,
        lambda p: _grasp_shifted(p, 10, 0.02),
        "held",
        10,
        ("the hand", "body1"),
    ),
    Mutation(
        "held body rotated during a holding motion",
        T3,
        lambda p: _grasp_rotated(p, 6),
        "held",
        6,
        ("the hand", "body2"),
    ),
    Mutation(
        "body placed floating", T3, lambda p: _place_z(p, 11, 0.03), "placement", 11, ("body1", "table2")
    ),
    Mutation(
        "body placed sunk into the table",
        T3,
        lambda p: _place_z(p, 3, -0.02),
        "placement",
        3,
        ("body3", "table2"),
    ),
    Mutation("body placed outside its region", T3, _region_moved, "placement", 3, ("body3", "region2")),
    Mutation("body placed overlapping another", T3, _placed_on_another, "placement", 7, ("body2", "body3")),
    Mutation("arm link through the table", T3, _arm_through_table, "collision", 0, ("robot link", "table1")),
    Mutation("arm link through a blocker", T3, _arm_through_blocker, "collision", 0, ("robot link", "body")),
    Mutation(
        "link below the floor",
        T3,
        lambda p: _insert(p, 0, BELOW_FLOOR),
        "floor",
        0,
        ("robot link", "the floor"),
    ),
    Mutation(
        "wrong grasp at pick", T3, lambda p: _grasp_shifted(p, 9, 0.03), "grasp", 9, ("the hand", "body1")
    ),
    Mutation(
        "missing action (a holding motion)",
        T3,
        lambda p: _drop_action(p, 2),
        "continuity",
        2,
        ("previous configuration",),
    ),
    Mutation(
        "goal not reached",
        T3,
        lambda p: _drop_where(p, lambda k, _a: k >= 8),
        "goal",
        None,
        ("body1", "region2"),
    ),
    Mutation("self-collision", T3, _self_collision, "collision", 0, ("robot link", "robot link")),
    Mutation(
        "cooked before cleaned",
        COOK,
        lambda p: _drop_where(p, lambda _k, a: a["name"] == "clean"),
        "order",
        7,
        ("body1", "stove"),
    ),
    Mutation(
        "mobile base through a counter",
        COOK,
        _base_through_counter,
        "collision",
        0,
        ("mobile_base", "table_counter"),
    ),
    Mutation(
        "picked before detected (regrasp)",
        REGRASP,
        lambda p: _drop_where(p, lambda k, a: a["name"] == "detect-body" and k > 1),
        "order",
        6,
        ("camera", "body1"),
    ),
]
