"""Hyperparameters of the tree search, with the reason for each default."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

STOPS = ("first", "budget")


@dataclass
class SearchConfig:
    """PW-UCT hyperparameters (paper Sec. V; Alg. 8 for ``alpha``, eq. 14 for ``ucb_c``).

    - ``alpha = 0.5``: progressive-widening exponent. A node with ``M`` visits may have ``floor(M**alpha)``
      children; 0.5 (a new child at visits 1, 4, 9, ...) is the usual PW-UCT choice [28] and the
      reference's: it keeps refining good children while still sampling new bindings and skeletons.
    - ``alpha_root = 0.7``: the PW exponent of the root, which admits skeletons in cost order. Skeletons
      are cheap to admit and the feasible one is often far down the list (transport-3 needs about the 16th):
      with 0.5 it arrived after 256 playouts, with 0.7 after 54; transport-3 first plans fell from 1.5-3.6 s
      to 1.1-4.1 s on a loaded machine with half the evaluations. ``None`` uses ``alpha`` (Alg. 8).
    - ``alpha_transition = 0.3``: the PW exponent of transition nodes. Their children are new samples of
      the same IK and motion streams for the same decisions, nearly equivalent states; widening them as
      fast as decisions (0.5) split the visits over ~100 copies of one pick and starved the decisions
      below (regrasp seed 0: no plan in 60 s; with 0.3: 12.7 s, seeds 0-3 all solved). ``None``: ``alpha``.
    - ``ucb_c = sqrt(2)``: UCB1's exploration constant (eq. 14), matched to rewards in [0, 1.2].
    - ``budget_s = 60``: wall-clock limit of the search alone; the job's own budget minus skeleton time.
    - ``stop = "first"``: return the first concrete plan (the reference's behaviour); ``"budget"`` keeps
      improving the plan's cost until the budget ends (the paper's anytime variant).
    - ``in_flight = 1``: playouts in flight at once. 1 with a seed is fully deterministic; 0 means "as many
      as the evaluator's capacity" (tree parallelism with virtual loss).
    - ``seed = 0``: every random choice derives from it and the request's content, never a shared RNG.
    - ``voronoi_candidates = 8``: candidates asked of a continuous decision stream per new child; the one
      farthest from the siblings is kept (Alg. 5). 8 spreads samples well at the cost of 8 cheap samples.
    - ``motion_scale = 1.0``: the motion cost (domain units: path length) that halves eq. 13's motion term;
      see :mod:`.reward`.
    - ``max_iterations = None``: optional cap on playouts (tests use it for time-independent results).
    - ``directed = True``: failure-directed skeleton choice. A failure that names its blockers (IK of body1
      blocked by body2) puts the skeletons that move the blockers before the blocked step first in line at
      the root, and asks the skeleton source for skeletons planned under that constraint (see
      :mod:`services.planner.skeletons.hints`). Measured in bench/results/.../directed.md.
    - ``root_widening = "work"``: what the root's progressive widening counts. ``"work"``: playouts that
      evaluated something new and made no skeleton deeper (depth before breadth, :mod:`.admission`);
      ``"visits"``: every playout, Alg. 8 as in the paper (kept to measure the difference: ``etamp bench
      examples --root-widening both``).
    - ``max_nodes = 500_000``: a memory guard (a node costs about 2 KB): the search stops when its tree
      reaches this size, keeping its best plan. The toy family grows ~20k nodes/s; pybullet families are
      bounded by stream time long before this.
    """

    alpha: float = 0.5
    alpha_transition: float | None = 0.3
    alpha_root: float | None = 0.7
    ucb_c: float = math.sqrt(2)
    budget_s: float = 60.0
    stop: Literal["first", "budget"] = "first"
    in_flight: int = 1
    seed: int = 0
    voronoi_candidates: int = 8
    motion_scale: float = 1.0
    max_iterations: int | None = None
    max_nodes: int = 500_000
    directed: bool = True
    root_widening: Literal["work", "visits"] = "work"

    @property
    def root_alpha(self) -> float:
        return self.alpha if self.alpha_root is None else self.alpha_root

    @property
    def transition_alpha(self) -> float:
        return self.alpha if self.alpha_transition is None else self.alpha_transition

    def validate(self) -> None:
        """Raise ValueError naming the bad field and its allowed range."""
        if not 0.0 < self.alpha < 1.0:
            raise ValueError(f"alpha must be in (0, 1), got {self.alpha}")
        if self.alpha_transition is not None and not 0.0 < self.alpha_transition < 1.0:
            raise ValueError(f"alpha_transition must be in (0, 1) or None, got {self.alpha_transition}")
        if self.alpha_root is not None and not 0.0 < self.alpha_root < 1.0:
            raise ValueError(f"alpha_root must be in (0, 1) or None, got {self.alpha_root}")
        if self.ucb_c < 0:
            raise ValueError(f"ucb_c must be >= 0, got {self.ucb_c}")
        if not self.budget_s > 0:
            raise ValueError(f"budget_s must be > 0, got {self.budget_s}")
        if self.stop not in STOPS:
            raise ValueError(f"stop must be one of {STOPS}, got {self.stop!r}")
        if self.in_flight < 0:
            raise ValueError(f"in_flight must be >= 0 (0 = evaluator capacity), got {self.in_flight}")
        if self.voronoi_candidates < 1:
            raise ValueError(f"voronoi_candidates must be >= 1, got {self.voronoi_candidates}")
        if not self.motion_scale > 0:
            raise ValueError(f"motion_scale must be > 0, got {self.motion_scale}")
        if self.max_nodes < 10:
            raise ValueError(f"max_nodes must be >= 10, got {self.max_nodes}")
        if self.root_widening not in ("work", "visits"):
            raise ValueError(f"root_widening must be 'work' or 'visits', got {self.root_widening!r}")
        if self.max_iterations is not None and self.max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1 or None, got {self.max_iterations}")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)
