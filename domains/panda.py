"""The robots a scene may name, as data every part shares (pure Python, no pybullet): the pybullet worlds,
the domain models, the plan files and the recordings take these numbers from here.

Both robots are the Franka Panda of ``pybullet_data``. Configurations: 7 arm joints for ``panda``;
``[x, y, yaw, 7 arm joints]`` for ``mobile_panda``, the Panda on a box platform whose planar base moves.
"""

from __future__ import annotations

from collections.abc import Sequence

ROBOT_KINDS = ("panda", "mobile_panda")
ARM_JOINTS = 7
HOME = (0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.785)  # the fixed Panda's arm before a plan
TUCK = (0.0, -1.2, 0.0, -2.9, 0.0, 1.8, 0.785)  # arm folded over the platform while the base drives
PLATFORM = (0.5, 0.4, 0.3)  # the mobile Panda's platform: length x width x height (metres)
FINGER_OPEN = 0.04  # each finger; the gripper stays open (kinematic grasps)


def start_conf(kind: str, base: Sequence[float]) -> list[float]:
    """Where a scene's robot starts: the arm at HOME for ``panda``; for ``mobile_panda`` the base pose
    ``base`` (x, y, z, yaw) as ``[x, y, yaw]`` with the arm tucked."""
    if kind == "mobile_panda":
        return [base[0], base[1], base[3], *TUCK]
    return list(HOME)
