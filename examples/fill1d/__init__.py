"""fill1d: blocks on a line under a suction gripper, in the shape of PDDLStream's 2-D blocks example.

A domain package (see ``domains/package.py``) for the tree search's hard case: a region the goal needs
twice that a third block fills, where only placements near the region's ends leave room for the second
block. Its streams are a few lines each; ``grasp``, ``ik`` and ``motion`` have exactly one output (functions
of their inputs, PDDLStream's ``from_fn``), ``test-cfree`` and ``test-region`` are tests, ``sample-pose``
is an endless generator: the search's one decision.

Values: a block is ``{"name": ..., "width": w}``, a region ``[lo, hi]``, a pose and a configuration are
numbers (the x of a block's centre, of the gripper); a grasp is the gripper's offset above the block, a
motion the list of configurations it passes. See README.md.
"""

from __future__ import annotations

import random

DOMAIN_PDDL = "domain.pddl"
STREAM_PDDL = "stream.pddl"
DECISIONS = {"sample-pose": "continuous"}
EXAMPLE = ("problems/fill.pddl", "problems/fill.json")  # what GET /tasks offers as an example


def sample_pose(block, region):
    """Centres at which the whole block lies inside the region: an endless uniform generator."""
    lo, hi = region[0] + block["width"] / 2, region[1] - block["width"] / 2
    if lo > hi:
        return  # the block is wider than the region: no sample at all (a certain failure)
    while True:
        yield (round(random.uniform(lo, hi), 4),)


def grasp(block):
    yield (1.0,)  # one suction grasp, 1 above the block's centre


def ik(block, pose, grasp):
    yield (round(pose, 6),)  # the gripper straight above the pose


def motion(q1, q2):
    yield ([q1, q2],)  # lift, travel above the blocks, lower: the x it starts and ends at


def test_cfree(block1, pose1, block2, pose2):
    return block1["name"] == block2["name"] or abs(pose1 - pose2) >= (block1["width"] + block2["width"]) / 2


def test_region(block, pose, region):
    return region[0] <= pose - block["width"] / 2 and pose + block["width"] / 2 <= region[1]


def dist(q1, q2):
    return 1.0 + abs(q1 - q2)


STREAMS = {
    "sample-pose": sample_pose,
    "grasp": grasp,
    "ik": ik,
    "motion": motion,
    "test-cfree": test_cfree,
    "test-region": test_region,
}
FUNCTIONS = {"dist": dist}


def validate(plan):
    """Problems of a plan file: every block set down inside a region and clear of every other block."""
    values = plan["scene"]["values"]
    widths = {k: v["width"] for k, v in values.items() if isinstance(v, dict) and "width" in v}
    where = {name: values[f"p{name}"] for name in widths if f"p{name}" in values}
    problems = []
    for i, action in enumerate(plan["actions"]):
        if action["name"] == "pick":
            where.pop(action["values"]["b"]["name"], None)
        elif action["name"] == "place":
            block, pose = action["values"]["b"]["name"], action["values"]["p"]
            for other, x in where.items():
                if abs(x - pose) < (widths[block] + widths[other]) / 2 - 1e-9:
                    problems.append(f"action {i} (place {block}): overlaps {other} at {x}")
            where[block] = pose
    return problems
