"""The playout reward, eq. 13: ``r = 0.1 * (depth_end / depth_i + 1 / motionCost) + r_success``.

``depth_end`` counts the decisions bound before the playout ended, ``depth_i`` the skeleton's decisions
(at least 1, so a skeleton without decisions still scores). The paper's ``1 / motionCost`` is unbounded
near zero motion (a playout failing before the robot moves would outscore any plan), so we use the
bounded, monotone ``1 / (1 + motionCost / motion_scale)`` in (0, 1]: 1 with no motion, 0.5 at
``motion_scale``. Rewards therefore lie in [0, 0.2] for failures and (1.1, 1.2] for plans, and among plans
a cheaper one always scores higher, which is what the anytime mode optimises.
"""

from __future__ import annotations


def reward(depth_end: int, depth_total: int, motion_cost: float, success: bool, motion_scale: float = 1.0) -> float:
    depth_term = depth_end / max(1, depth_total)
    motion_term = 1.0 / (1.0 + max(0.0, motion_cost) / motion_scale)
    return 0.1 * (depth_term + motion_term) + (1.0 if success else 0.0)
