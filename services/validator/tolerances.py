"""Every tolerance the validator applies, in one place (metres and radians).

They are the validator's own: chosen for a robot executing the plan, not copied from the planner.
"""

from __future__ import annotations

PENETRATION = 1e-3  # a robot link may touch anything, but not sink in deeper than this
HELD_PENETRATION = (
    2.5e-3  # the held body vs the world: at the grasp it still rests on its support (IK residual)
)
FINGER_PAD = 3e-3  # how deep a finger pad may press into the body it grasps
PAD_NORMAL_COS = 0.7  # a pad contact pushes along the fingers' closing axis (within about 45 degrees)
FLOOR = 1e-3  # how far below the floor plane a link or a body may reach
GRASP_POSITION = 5e-3  # the hand at a grasp or release: grasp frame this close to where the grasp puts it...
GRASP_ANGLE = 0.05  # ... and turned at most this much
POSE = 5e-3  # a body is "at" a pose: centre this close...
POSE_ANGLE = 0.05  # ... yaw this close
SUPPORT = 3e-3  # a body rests on a surface: its bottom this close to the surface's top
OVERLAP = 2e-3  # two resting bodies (or a body and a surface) may overlap this much (contact, not collision)
UPRIGHT = 0.05  # a released body stands upright: its z axis within this of the world's
GRASP_CHANGE = 1e-4  # a grasp value (tf component) may differ this much and still be the same grasp
JOINT_LIMIT = 1e-6  # rad beyond a URDF joint limit (the planner rounds to 1e-6)
STEP_SLACK = 1e-4  # a jump between dense states may exceed the step by this much (rounding)
