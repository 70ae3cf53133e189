"""A small transport-like scene and a hand-made plan for it, consistent with the robot's kinematics.

The plan's grasp configuration is found with pybullet IK here (a fresh Panda, not the recording's FK),
so the held body's pose in the recording can be checked against the hand independently. Used by the
recording tests and ``etamp bench recording`` (the cost of logging a world and a plan).
"""

from __future__ import annotations

import math
from typing import Any

from domains.panda import HOME as HOME_CONF
from domains.panda import TUCK

HOME = list(HOME_CONF)
TOP_GRASP = {"name": "top", "tf": [0.0, 0.0, 0.025, 0.0, 1.0, 0.0, 0.0]}  # hand z down, 2.5 cm below the top


def scene(kind: str = "panda") -> dict[str, Any]:
    base = [0.0, 0.0, 0.0, 0.0] if kind == "panda" else [-0.6, 0.0, 0.0, 0.0]
    return {
        "family": "transport" if kind == "panda" else "cook",
        "name": "recording-test",
        "bodies": [
            {
                "name": "body1",
                "shape": "box",
                "size": [0.05, 0.05, 0.1],
                "pose": [0.5, 0.0, 0.45, 0.0],
                "color": [0.9, 0.1, 0.1, 1],
            },
            {
                "name": "body2",
                "shape": "cylinder",
                "size": [0.06, 0.06, 0.12],
                "pose": [0.5, 0.2, 0.46, 0.0],
                "color": [0.1, 0.8, 0.2, 1],
            },
        ],
        "surfaces": [
            {
                "name": "table",
                "size": [0.6, 1.0, 0.4],
                "pose": [0.55, 0.0, 0.2, 0.0],
                "color": [0.8, 0.7, 0.55, 1],
            }
        ],
        "regions": [
            {
                "name": "region1",
                "surface": "table",
                "center": [0.5, 0.1],
                "size": [0.2, 0.4],
                "color": [0.5, 0.5, 0.9, 1],
            },
            {
                "name": "region2",
                "surface": "table",
                "center": [0.5, -0.3],
                "size": [0.2, 0.2],
                "color": [0.9, 0.5, 0.5, 1],
            },
        ],
        "robot": {"kind": kind, "base": base},
        "camera": {"name": "camera", "position": [0.5, 0.0, 1.5], "target": [0.5, 0.0, 0.4], "fov_deg": 60},
        "goal": [["On", "body1", "region2"]],
    }


def ik(target: list[float]) -> list[float]:
    """Arm joints putting the grasp frame at ``target`` pointing down (fixed Panda at the origin)."""
    import pybullet as p
    import pybullet_data

    cid = p.connect(p.DIRECT)
    try:
        robot = p.loadURDF(
            f"{pybullet_data.getDataPath()}/franka_panda/panda.urdf", useFixedBase=True, physicsClientId=cid
        )
        for j, v in enumerate(HOME):
            p.resetJointState(robot, j, v, physicsClientId=cid)
        down = p.getQuaternionFromEuler([math.pi, 0, 0])
        q = p.calculateInverseKinematics(
            robot, 11, target, down, maxNumIterations=200, residualThreshold=1e-5, physicsClientId=cid
        )
        return [round(v, 6) for v in q[:7]]
    finally:
        p.disconnect(cid)


def plan_file(kind: str = "panda") -> dict[str, Any]:
    """move_free -> pick body1 -> move_holding -> place on region2 (a plan file dict, version 1)."""
    sc = scene(kind)
    top = 0.45 + 0.05 - 0.025
    q_grasp = ik([0.5, 0.0, top])
    q_pre = ik([0.5, 0.0, top + 0.1])
    q_grasp2 = ik([0.5, -0.3, top])
    q_pre2 = ik([0.5, -0.3, top + 0.1])
    g = TOP_GRASP
    actions = [
        {
            "name": "move_free",
            "args": ["q0", "#q1", "#t1"],
            "values": {"q1": HOME, "q2": q_pre, "t": {}},
            "trajectory": [HOME, q_pre],
        },
        {
            "name": "pick",
            "args": ["body1", "p_body1", "#g", "#q1", "#t2"],
            "values": {"b": "body1", "p": [0.5, 0.0, 0.45, 0.0], "g": g, "q": q_pre, "t": {}},
            "trajectory": [q_pre, q_grasp, q_pre],
            "grasp_index": 1,
        },
        {
            "name": "move_holding",
            "args": ["#q1", "#q2", "body1", "#g", "#t3"],
            "values": {"q1": q_pre, "q2": q_pre2, "b": "body1", "g": g, "t": {}},
            "trajectory": [q_pre, q_pre2],
        },
        {
            "name": "place",
            "args": ["body1", "#p", "#g", "#q2", "#t4"],
            "values": {"b": "body1", "p": [0.5, -0.3, 0.45, 0.0], "g": g, "q": q_pre2, "t": {}},
            "trajectory": [q_pre2, q_grasp2, q_pre2],
            "grasp_index": 1,
        },
        {
            "name": "move_free",
            "args": ["#q2", "q0", "#t5"],
            "values": {"q1": q_pre2, "q2": HOME, "t": {}},
            "trajectory": [q_pre2, HOME],
        },
    ]
    return {
        "version": 1,
        "status": "succeeded",
        "cost": 3.2,
        "scene": sc,
        "robot_dof": 7 if kind == "panda" else 10,
        "actions": actions,
    }


def mobile_plan_file() -> dict[str, Any]:
    """The mobile Panda drives its base (arm tucked), then cleans body1 (an action without trajectory)."""
    sc = scene("mobile_panda")
    tuck = list(TUCK)
    start, goal = [-0.6, 0.0, 0.0], [-0.2, 0.4, math.pi / 2]
    actions = [
        {
            "name": "move_base",
            "args": ["q0", "#bq", "#t"],
            "values": {"bq1": start, "bq2": goal, "t": {}},
            "trajectory": [start + tuck, goal + tuck],
        },
        {"name": "clean", "args": ["body1", "region1"], "values": {"b": "body1", "r": "region1"}},
    ]
    return {
        "version": 1,
        "status": "succeeded",
        "cost": 1.0,
        "scene": sc,
        "robot_dof": 10,
        "actions": actions,
    }
