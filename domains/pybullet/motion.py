"""Motion planning: straight line first, then the caller's candidate paths, else OMPL RRTConnect; then
seeded shortcutting and a dense final check of every path.

A validity test is either a plain ``conf -> bool`` or a :class:`PathCheck` that also checks a densified
path at once (domains/pybullet/validity.py: a memo and a broad phase before Bullet's narrow phase).

Validity checking resolution: OMPL checks edges at ``RESOLUTION`` (radians, or metres for the base) by
setting the fraction of the space extent explicitly (the default, 1% of the extent, let simplified paths
through obstacles). Every returned path is re-checked at ``DENSE_STEP`` (0.01 rad per joint / 0.01 m,
as `etamp validate`) and rejected if any interpolated state collides. Motion cost (eq. 13) is the
joint-space path length, a documented proxy for the swept volume (base paths: metres plus 0.3 x radians
of yaw).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

ou.setLogLevel(ou.LogLevel.LOG_NONE)  # setSeed after first use logs an error but stays deterministic

RESOLUTION = (
    0.05  # measured: 18% less CPU than 0.025 on regrasp holding motions, no extra dense-check failures
)
DENSE_STEP = 0.01  # the validator replays at 0.01 too
YAW_WEIGHT = 0.3

Path = list[list[float]]
Valid = Callable[[Sequence[float]], bool]


@runtime_checkable
class PathCheck(Protocol):
    """A validity test that also checks the states of a densified path at once."""

    def __call__(self, conf: Sequence[float]) -> bool: ...

    def first_invalid(self, states: Sequence[Sequence[float]]) -> int | None: ...


def dense(path: Sequence[Sequence[float]], step: float = DENSE_STEP) -> np.ndarray:
    """The states of :func:`interpolate` as one (n, dof) array."""
    if len(path) == 0:
        return np.zeros((0, 0))
    pts = np.asarray(path, float)
    parts = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n = max(1, math.ceil(float(np.max(np.abs(b - a))) / step))
        parts.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(parts)


def interpolate(path: Sequence[Sequence[float]], step: float = DENSE_STEP) -> Path:
    """Insert states so that no coordinate changes by more than ``step`` between neighbours."""
    return dense(path, step).tolist() if len(path) else []


def first_invalid(path: Sequence[Sequence[float]], valid: Valid, step: float = DENSE_STEP) -> int | None:
    """Index (in the densified path) of an invalid state, or None. Every 5th state is checked first so a
    colliding path fails fast; a valid one costs the same as a plain sweep."""
    check = getattr(valid, "first_invalid", None)  # a PathCheck (isinstance on a Protocol costs 20 us)
    if check is not None:
        return check(dense(path, step)) if len(path) else None
    states = interpolate(path, step)
    for i in [*range(0, len(states), 5), *(k for k in range(len(states)) if k % 5)]:
        if not valid(states[i]):
            return i
    return None


def path_length(path: Sequence[Sequence[float]], base: bool = False) -> float:
    total = 0.0
    for a, b in itertools.pairwise(path):
        d = np.asarray(b, float) - np.asarray(a, float)
        if base:
            total += math.hypot(d[0], d[1]) + YAW_WEIGHT * abs(d[2]) + float(np.linalg.norm(d[3:]))
        else:
            total += float(np.linalg.norm(d))
    return total


class _DenseMotions(ob.MotionValidator):
    """RRTConnect's edges checked as a whole at ``RESOLUTION`` (as OMPL's own validator does) by a
    :class:`PathCheck`: its broad phase sees every state of an edge at once instead of one validity call per
    state. The path it returns is re-checked at ``DENSE_STEP`` as every path is."""

    def __init__(self, si: ob.SpaceInformation, valid: PathCheck, dim: int):
        super().__init__(si)
        self.valid = valid
        self.dim = dim

    def checkMotion(self, s1, s2, *last_valid) -> bool:  # OMPL calls it by this name
        a = [s1[i] for i in range(self.dim)]
        b = [s2[i] for i in range(self.dim)]
        return self.valid.first_invalid(dense([a, b], RESOLUTION)) is None


def _shortcut(path: Path, valid: Valid, rng: np.random.Generator, tries: int = 20) -> Path:
    path = [list(q) for q in path]
    for _ in range(tries):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), 2, replace=False))
        if j - i < 2:
            continue
        if first_invalid([path[i], path[j]], valid) is None:
            path = path[: i + 1] + path[j:]
    return path


def plan(
    start: Sequence[float],
    goal: Sequence[float],
    lower: Sequence[float],
    upper: Sequence[float],
    valid: Valid,
    seed: int,
    timeout_s: float = 2.0,
    candidates: Iterable[Sequence[Sequence[float]]] = (),
) -> tuple[Path | None, str]:
    """A densely checked collision-free path from start to goal, or (None, why). ``candidates``: paths
    from start to goal to try, in order, after the straight line and before RRTConnect."""
    if not valid(start):
        return None, "start configuration in collision"
    # the goal is checked as the last state of the straight line: on its own only when that line fails
    if first_invalid([start, goal], valid) is None:
        return [list(start), list(goal)], ""
    if not valid(goal):
        return None, "goal configuration in collision"
    for path in candidates:  # made as they are needed
        if first_invalid(path, valid) is None:
            return [list(q) for q in path], ""
    dim = len(start)
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for i in range(dim):
        bounds.setLow(i, float(min(lower[i], start[i], goal[i])))
        bounds.setHigh(i, float(max(upper[i], start[i], goal[i])))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: valid([s[i] for i in range(dim)]))
    si.setStateValidityCheckingResolution(RESOLUTION / space.getMaximumExtent())
    edges = _DenseMotions(si, valid, dim) if isinstance(valid, PathCheck) else None
    if edges is not None:
        si.setMotionValidator(edges)
    si.setup()
    rng = np.random.default_rng(seed)
    for attempt in range(3):
        ou.RNG.setSeed(int(seed * 2 + attempt) % (2**31 - 1) + 1)
        pdef = ob.ProblemDefinition(si)
        s, g = space.allocState(), space.allocState()
        for i in range(dim):
            s[i] = float(start[i])
            g[i] = float(goal[i])
        pdef.setStartAndGoalStates(s, g)
        planner = og.RRTConnect(si)
        planner.setProblemDefinition(pdef)
        planner.setup()
        status = planner.solve(timeout_s)
        if not pdef.hasExactSolution():
            return None, f"RRTConnect found no path in {timeout_s:.1f} s ({status})"
        sol = pdef.getSolutionPath()
        path = [[sol.getState(k)[i] for i in range(dim)] for k in range(sol.getStateCount())]
        path = _shortcut(path, valid, rng)
        if first_invalid(path, valid) is None:
            return path, ""
    return None, "every RRTConnect path failed the dense re-check"
