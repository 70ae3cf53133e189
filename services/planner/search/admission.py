"""When the root admits its next skeleton: depth before breadth, counted in work, never in time.

The root widens by progressive widening (Alg. 8) like every node, but its count is not its visits:

- a playout that evaluated nothing new (every result came from the cache: a near-copy of a skeleton
  replaying what another already found) is no work, and does not widen the root;
- a playout that got its skeleton deeper than any before it (more decisions bound) does not widen the root
  either: that skeleton is deepened before the root takes another.

So ``M`` is the number of playouts that evaluated something and made no skeleton deeper, and the root may
have ``floor(M ** alpha_root)`` live skeletons (at least one). Measured on the kitchen example's seed 5 and
a 1-D region-filling task (see the README): with visits, hundreds of near-copies each got about ten
playouts, all replaying one cached failure.

Answers of the skeleton source are taken without idling: in the deterministic mode (one playout in
flight) an answer is waited for only when the search needs it (nothing pending and the root may widen,
or no live skeleton left) or once the search has done ``patience`` more work since asking (so what is
admitted when is a function of counted work, never of how fast the planner answered); otherwise answers
are taken as they come, and waited for only when no live skeleton is left. The time spent waiting is in
the search's statistics.
"""

from __future__ import annotations

import math

PATIENCE_MIN = 8  # work (playouts, see above) a deterministic search does before it waits for an answer ...
PATIENCE_SHARE = 4  # ... or this fraction of the work it had done when it asked, whichever is more


class RootWork:
    """The root's progressive-widening count, and the patience of a deterministic search with answers."""

    def __init__(self) -> None:
        self.work = 0  # playouts that evaluated something new and got no skeleton deeper
        self.deeper = 0  # playouts that got their skeleton deeper than before
        self.idle = 0  # playouts that evaluated nothing new

    def count(self, evaluated: bool, deeper: bool) -> None:
        if deeper:
            self.deeper += 1
        elif evaluated:
            self.work += 1
        else:
            self.idle += 1

    def allows(self, live: int, pending: int, alpha: float) -> bool:
        """May the root take another skeleton, with ``live`` open ones and ``pending`` being created?"""
        return live == 0 or live + pending < max(1, math.floor(self.work**alpha))

    def due(self, asked_at: int) -> bool:
        """Has a deterministic search worked long enough since asking (at work ``asked_at``) to wait?"""
        return self.work - asked_at >= max(PATIENCE_MIN, asked_at // PATIENCE_SHARE)
