"""The playout reward, after eq. 13: ``r = 0.1 * (depth_end / depth_i + 1 / motionCost) + r_success``.

``depth_end`` counts the decisions bound before the playout ended, ``depth_i`` the skeleton's decisions.
Two deliberate changes keep eq. 13's two preferences (get deep, move little) without its traps:

- The paper's ``1 / motionCost`` is unbounded near zero motion, so we use the bounded, monotone
  ``m = 1 / (1 + motionCost / motion_scale)`` in (0, 1]: 1 with no motion, 0.5 at ``motion_scale``.
- The motion preference is weighted by the progress: ``r = 0.1 * progress * (1 + m)``. Added as in eq. 13,
  a playout that fails before the robot moves (m = 1) outscores one that binds every decision after some
  motion and fails at the last step, so UCB learns to fail early: on the regrasp task the search spread its
  visits evenly over the five grasp directions in the drawer, four of which can never work. Weighted, a
  deeper failure never scores below a shallower one, and at equal depth less motion still scores higher.

Rewards lie in [0, 0.2] for failures and (1.1, 1.2] for plans; among plans a cheaper one always scores
higher, which is what the anytime mode optimises.
"""

from __future__ import annotations


def reward(
    depth_end: int, depth_total: int, motion_cost: float, success: bool, motion_scale: float = 1.0
) -> float:
    progress = 1.0 if success else depth_end / max(1, depth_total)
    motion_term = 1.0 / (1.0 + max(0.0, motion_cost) / motion_scale)
    return 0.1 * progress * (1.0 + motion_term) + (1.0 if success else 0.0)
