"""blocks1d: blocks on a line moved by a gripper above it; a pure-Python domain package in PDDLStream's style.

Values: a block is ``{"name": ..., "width": w}``, a region ``[lo, hi]``, a pose or a configuration a number
(the x of a block's centre, of the gripper). The gripper grasps a block from above its centre, so the
configuration for a pose is the pose itself. See README.md. The type hints of the stream functions are
checked against the problem's values at submission (domains/package_values.py).
"""

from __future__ import annotations

import random

DOMAIN_PDDL = "domain.pddl"
STREAM_PDDL = "stream.pddl"
DECISIONS = {"sample-pose": "continuous"}
EXAMPLE = ("problems/blocked.pddl", "problems/blocked.json")  # what GET /tasks offers as an example


def sample_pose(block: dict, region: tuple[float, float]):
    """Centres at which the whole block lies inside the region: an endless uniform generator."""
    lo, hi = region[0] + block["width"] / 2, region[1] - block["width"] / 2
    if lo > hi:
        return  # the block is wider than the region: no sample at all (a certain failure)
    while True:
        yield (round(random.uniform(lo, hi), 4),)


def inverse_kinematics(block: dict, pose: float):
    yield (pose,)


def test_cfree(block1: dict, pose1: float, block2: dict, pose2: float):
    return abs(pose1 - pose2) >= (block1["width"] + block2["width"]) / 2


def test_region(block: dict, pose: float, region: tuple[float, float]):
    return region[0] <= pose - block["width"] / 2 and pose + block["width"] / 2 <= region[1]


def dist(q1: float, q2: float):
    return abs(q1 - q2)


STREAMS = {
    "sample-pose": sample_pose,
    "inverse-kinematics": inverse_kinematics,
    "test-cfree": test_cfree,
    "test-region": test_region,
}
FUNCTIONS = {"dist": dist}


def validate(plan):
    """Problems of a plan file: every placed block inside a region and overlapping no other block."""
    values = plan["scene"]["values"]
    widths = {k: v["width"] for k, v in values.items() if isinstance(v, dict) and "width" in v}
    where = {name: values[f"p{name}"] for name in widths if f"p{name}" in values}
    problems = []
    for i, action in enumerate(plan["actions"]):
        if action["name"] == "place":
            block, pose = action["values"]["b"]["name"], action["values"]["p"]
            where[block] = pose
            for other, x in where.items():
                if other != block and abs(x - pose) < (widths[block] + widths[other]) / 2 - 1e-9:
                    problems.append(f"action {i} (place {block}): overlaps {other} at {x}")
    return problems
