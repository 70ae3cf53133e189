"""Collision checks of configurations and densified paths in one world state: each state checked once,
and Bullet's narrow phase paid only where boxes cannot tell.

A :class:`Validity` answers "is this configuration free?" for the world as its caller set it up, in one or
several *modes* (an inverse-kinematics path must be free with the body resting at its pose and with the
body in the hand). For a whole path (:meth:`Validity.first_invalid`) it asks, in order:

1. the memo: a state this object checked before (the shortcut's tries, the final re-check, a path and its
   reverse) is not checked again;
2. the broad phase (domains/pybullet/broadphase.py): every pair apart by its boxes: free;
3. Bullet on the pairs the boxes could not tell apart, alone (``getClosestPoints`` within the margin; up to
   ``NARROW_PAIRS`` of them): none within the margin: free;
4. the full check (``World.collision`` in every mode), which alone can reject a state.

The broad phase leaves to one full check the pairs that never change; the first full check that passes
settles them, and until one has, nothing is cleared without the full check. Only the configuration
entries ``moving`` may differ between the states one object sees (the arm's joints with the base parked,
or the base with the arm as it is); a state that differs elsewhere is checked in full.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pybullet as p

from domains.pybullet.broadphase import MARGIN, BroadPhase, Pair
from domains.pybullet.planar import PlanarPhase

NARROW_PAIRS = 4  # more pairs in doubt than this: the full check straight away
FEW = 12  # paths of this many states or fewer are checked in full, state by state (cheaper than a screen)
SPLIT = 100  # arm paths this long are screened a fifth first
Mode = Callable[[], None] | None  # puts the world in a mode (what is held, the target); None: as it is


def arm_columns(world: Any) -> list[int]:
    return list(range(3, 10)) if world.mobile else list(range(7))


BASE_COLUMNS = [0, 1, 2]


class Validity:
    def __init__(
        self,
        world: Any,
        moving: Sequence[int],
        modes: Sequence[Mode] = (None,),
        resting: Sequence[float] | None = None,
    ):
        """``resting``: with two modes, the first the held body resting at this pose, the second the body
        in the hand: one broad phase screens both (the links' pairs with the rest of the world are the same
        in both)."""
        self.world = world
        self.moving = list(moving)
        self.modes = list(modes)
        self.resting = list(resting) if resting is not None else None
        self._phases: list[BroadPhase | PlanarPhase | None] = [None] * len(self.modes)
        self._combined: BroadPhase | None = None
        self._fixed = [c for c in range(world.dof) if c not in self.moving]
        # the fixed entries as a slice when they are one run (the arm behind the base): no gather per path
        run = bool(self._fixed) and self._fixed == list(range(self._fixed[0], self._fixed[-1] + 1))
        self._fixed_cols: slice | list[int] = (
            slice(self._fixed[0], self._fixed[-1] + 1) if run else self._fixed
        )
        self._reference: np.ndarray | None = None  # the fixed entries' values
        # state -> None (free) or (what it hit, the movable body, the robot's link)
        self.memo: dict[tuple[float, ...], Verdict] = {}
        self._settled = False  # a full check passed: the pairs that never change are free
        self._shared: BaseState | None = None  # a base motion's: what others in its world state learnt
        self._bound = False
        self.last_hit: str | None = None
        self.last_blocker: str | None = None  # the movable body of the last hit (World.last_blocker)
        self.last_link: int | None = None  # the robot's link in the last hit (None: the held body's)
        self.on_hit: Callable[[], None] | None = None  # called with the world posed at a rejected state
        self.counts = {"states": 0, "memo": 0, "boxes": 0, "pairs": 0, "full": 0}

    @property
    def settled(self) -> bool:
        return self._shared.settled if self._shared is not None else self._settled

    @settled.setter
    def settled(self, value: bool) -> None:
        if self._shared is not None:
            self._shared.settled = value
        self._settled = value

    def _bind(self, conf: Sequence[float]) -> None:
        """On the first state this object sees: a base motion (only the base moves, the world as it is)
        shares the memo and the settled pairs of every base motion in the same world state, so the start
        of one motion that another already checked is not checked again."""
        if self._bound:
            return
        self._bound = True
        if not (self._planar() and self.modes == [None] and self.world.target is None):
            return
        self._fits(np.asarray(conf, float)[None])  # the arm: part of the world state
        assert self._reference is not None
        self._shared = _base_state(self.world, self.world.chain(), self._reference.tolist())
        self.memo = self._shared.memo

    # ------------------------------------------------------------ one state

    def check(self, conf: Sequence[float]) -> str | None:
        """None when ``conf`` is free in every mode, else what it collides with (always the full check)."""
        self._bind(conf)
        key = tuple(np.round(np.asarray(conf, float), 9).tolist())  # as _keys
        self.counts["states"] += 1
        if key in self.memo:
            self.counts["memo"] += 1
            return self._remembered(key)
        return self._full(key, conf)

    def _remembered(self, key: tuple[float, ...]) -> str | None:
        hit = self.memo[key]
        if hit is None:
            return None
        self.last_hit, self.last_blocker, self.last_link = hit
        return hit[0]

    def __call__(self, conf: Sequence[float]) -> bool:
        return self.check(conf) is None

    def _pose(self, m: int, conf: Sequence[float]) -> None:
        mode = self.modes[m]
        if mode is not None:
            mode()
        self.world.set_conf(conf)

    def _full(self, key: tuple[float, ...], conf: Sequence[float]) -> str | None:
        self.counts["full"] += 1
        # the platform's rule comes first in every mode and needs nothing posed: a base through a counter
        # (most rejected base states) costs no Bullet detection; a caller that looks at a rejected state
        # (on_hit) gets the world posed there as before
        early = self.world.mobile and self.on_hit is None
        hit = self.world.platform_hit(conf[0], conf[1], conf[2]) if early else None
        if hit is not None:
            self.last_hit, self.last_blocker = hit, self.world.last_blocker()
            self.last_link = self.world.checker.last_link
        for m in range(len(self.modes) if hit is None else 0):
            self._pose(m, conf)
            hit = self.world.collision(platform=not early)
            if hit is not None:
                self.last_hit, self.last_blocker = hit, self.world.last_blocker()
                self.last_link = self.world.checker.last_link
                if self.on_hit is not None:
                    self.on_hit()
                break
        self.memo[key] = None if hit is None else (hit, self.last_blocker, self.last_link)
        if hit is None and not self.settled and self._fits(np.asarray(conf, float)[None])[0]:
            self.settled = True
        return hit

    # ------------------------------------------------------------ a path

    def first_invalid(self, states: Sequence[Sequence[float]]) -> int | None:
        """Index of a state that collides (every 5th state is looked at first, so a blocked path fails
        fast), or None when all are free."""
        arr = np.asarray(states, float).reshape(len(states), -1)
        n = len(arr)
        if n == 0:
            return None
        self._bind(arr[0])
        self.counts["states"] += n
        if not self.settled and self._state(arr, 0, []) is not None:
            return 0  # the first full check, which settles the pairs that never change
        if n <= FEW:  # the broad phase costs more than a few full checks
            for i in range(n):
                if self._state(arr, i, None) is not None:
                    return i
            return None
        index = np.arange(n)
        # an arm's path a fifth first (a blocked one is found there); the planar test is cheap enough whole
        parts = [index] if self._planar() or n < SPLIT else [index[::5], index[index % 5 != 0]]
        for part in parts:
            if not len(part):
                continue
            sub = arr[part]
            clear, doubts = self._screen(sub)
            self.counts["boxes"] += int(clear.sum())
            for k in np.nonzero(~clear)[0].tolist():
                if self._state(sub, k, doubts(k)) is not None:
                    return int(part[k])
        return None

    def cleared(self, states: Sequence[Sequence[float]]) -> np.ndarray:
        """Which ``states`` this object shows free without the full check (the boxes, or Bullet on the
        pairs in doubt): every one of them must pass the full check (tests/domains/pybullet/
        test_broadphase.py). None before a full check has passed."""
        arr = np.asarray(states, float).reshape(len(states), -1)
        if len(arr):
            self._bind(arr[0])
        clear, doubts = self._screen(arr)
        for i in np.nonzero(~clear)[0].tolist():
            pairs = doubts(i)
            clear[i] = self.settled and pairs is not None and self._narrow(arr[i], pairs)
        return clear

    def _screen(self, arr: np.ndarray) -> tuple[np.ndarray, Callable[[int], list[list[Pair]] | None]]:
        """The broad phase over a batch: which states are free by the boxes, and for each other state the
        pairs in doubt per mode (None: a state this object's pairs do not fit)."""
        n = len(arr)
        fits = self._fits(arr)
        clear = fits.copy()
        # each distinct state once (an arm's path and its way back), the links' frames once for every mode
        planar = self._planar()
        if planar or n < 64:  # twins come from long paths and their way back
            first = inverse = np.arange(int(fits.sum()))
        else:
            rounded = np.round(arr[fits], 9)
            _unique, first, inverse = np.unique(rounded, axis=0, return_index=True, return_inverse=True)
        fit = np.nonzero(fits)[0]
        where = fit[first]
        frames = None if planar or not len(where) else self.world.chain().frames(arr[where])
        shared: dict[int, np.ndarray] = {}
        ok = np.ones(len(where), bool)
        # per mode, the pairs in doubt as (distinct state, pair) rows sorted by state, looked up on demand:
        # a path's loop stops at its first colliding state, so most states in doubt are never asked about
        found: list[tuple[np.ndarray, np.ndarray, list[Pair]]] = []
        doubt: list[dict[int, list[Pair]]] = [{} for _ in self.modes]  # combined: per mode, twin -> pairs
        if len(where) and self.resting is not None:  # both modes at once; each pair says its mode
            combined = self._both()
            free, si, pk = combined.test(arr[where], frames, shared)
            ok &= free
            for i, k in zip(si.tolist(), pk.tolist(), strict=True):
                pair = combined.pairs[k]
                doubt[1 if pair.mode == 1 else 0].setdefault(i, []).append(pair)
        elif len(where):
            for m in range(len(self.modes)):
                phase = self._phase(m)
                free, si, pk = phase.test(arr[where], frames, shared)
                ok &= free
                order = np.argsort(si, kind="stable")  # (nonzero's row order sorts them already)
                found.append((si[order], pk[order], phase.pairs))
        clear[fit] = ok[inverse.reshape(-1)] if len(where) else True
        twin = np.full(n, -1)  # each state's distinct twin
        twin[fit] = inverse.reshape(-1)
        if not self.settled:  # nothing is cleared before a full check passed
            clear[:] = False

        def doubts(i: int) -> list[list[Pair]] | None:
            if not fits[i]:
                return None
            t = int(twin[i])
            if self.resting is not None:
                return [d.get(t, []) for d in doubt]
            out = []
            for si, pk, pairs in found:
                lo, hi = np.searchsorted(si, [t, t + 1])
                out.append([pairs[k] for k in pk[lo:hi].tolist()])
            return out

        return clear, doubts

    def _state(self, arr: np.ndarray, i: int, doubts: list[list[Pair]] | None) -> str | None:
        """One state of a path: the memo, Bullet on the pairs in doubt (``doubts``: per mode; None: not
        fit for them), else the full check."""
        key = _keys(arr[i : i + 1])[0]
        if key in self.memo:
            self.counts["memo"] += 1
            return self._remembered(key)
        if self.settled and doubts is not None and self._narrow(arr[i], doubts):
            self.counts["pairs"] += 1
            return None
        return self._full(key, arr[i])

    def _narrow(self, conf: np.ndarray, doubts: list[list[Pair]]) -> bool:
        """Whether Bullet finds every pair in doubt apart by the margin (mode by mode)."""
        doubts = [list(dict.fromkeys(d)) for d in doubts]
        if sum(len(d) for d in doubts) > NARROW_PAIRS:
            return False
        cid = self.world.cid
        for m, pairs in enumerate(doubts):
            if not pairs:
                continue
            if any(pr.exact for pr in pairs):
                return False
            self._pose(m, conf.tolist())
            for pr in pairs:
                if p.getClosestPoints(
                    pr.body_a, pr.body_b, MARGIN, pr.link_a, pr.link_b, physicsClientId=cid
                ):
                    return False
        return True

    def _phase(self, m: int) -> BroadPhase | PlanarPhase:
        """Mode ``m``'s broad phase (the planar one when only the mobile base moves), built on first use
        with the world in that mode; call after ``_fits`` saw a state."""
        phase = self._phases[m]
        if phase is None:
            mode = self.modes[m]
            if mode is not None:
                mode()
            chain = self.world.chain()
            if self._planar():
                assert self._reference is not None
                state = self._shared or _base_state(self.world, chain, self._reference.tolist())
                if state.phase is None:
                    state.phase = PlanarPhase(self.world, chain, self._reference.tolist())
                phase = state.phase
            else:
                phase = BroadPhase(self.world, chain, self.moving)
            self._phases[m] = phase
        return phase

    def _both(self) -> BroadPhase:
        """The phase of both modes (``resting``), built with the body in the hand."""
        if self._combined is None:
            mode = self.modes[1]
            if mode is not None:
                mode()
            self._combined = BroadPhase(self.world, self.world.chain(), self.moving, resting=self.resting)
        return self._combined

    def planar(self, conf: Sequence[float]) -> PlanarPhase:
        """The planar broad phase of a base-moving object (its footprints serve the base's path planner),
        for configurations that share ``conf``'s arm."""
        self._bind(conf)
        self._fits(np.asarray(conf, float)[None])
        phase = self._phase(0)
        if not isinstance(phase, PlanarPhase):
            raise ValueError("only an object whose moving entries are the mobile base's has a planar phase")
        return phase

    def _planar(self) -> bool:
        return bool(self.world.mobile) and set(self.moving) == set(BASE_COLUMNS)

    def _fits(self, arr: np.ndarray) -> np.ndarray:
        """Which states keep the fixed entries of the first state this object saw."""
        if self._reference is None:
            self._reference = arr[0, self._fixed_cols].copy()
        return np.all(arr[:, self._fixed_cols] == self._reference, axis=1)


PLANAR_KEPT = 32  # world states kept per world: base motions are asked in the same state many times
Verdict = tuple[str, str | None, int | None] | None  # None: free; else what it hit, the body, the link


class BaseState:
    """What the base motions in one world state (the bodies, what is held and how, the arm) share: the
    planar phase (built on first use) and the full checks' verdicts."""

    def __init__(self) -> None:
        self.phase: PlanarPhase | None = None
        self.memo: dict[tuple[float, ...], Verdict] = {}
        self.settled = False


def _base_state(world: Any, chain: Any, arm: list[float]) -> BaseState:
    """The world's current state as base motions see it, kept for the next base motion in the same state
    (the least recently made goes first)."""
    grasp = tuple(world.held_grasp["tf"]) if world.held is not None and world.held_grasp else None
    bodies = tuple(
        tuple(v for part in p.getBasePositionAndOrientation(u, physicsClientId=world.cid) for v in part)
        for u in world.ids.values()
        if u != world.held
    )
    key = (tuple(arm), world.held, grasp, bodies)
    kept: dict[Any, BaseState] = chain.memo("base-states", dict)
    if key not in kept:
        if len(kept) >= PLANAR_KEPT:
            kept.pop(next(iter(kept)))
        kept[key] = BaseState()
    return kept[key]


def _keys(arr: np.ndarray) -> list[tuple[float, ...]]:
    """Memo keys: states equal to 1e-9 (a path and its reverse interpolate to such twins) are one state."""
    return [tuple(k) for k in np.round(arr, 9).tolist()]


class WithTail:
    """A :class:`Validity` over the leading entries of its configurations, the rest fixed (``tail``): the
    base's ``[x, y, yaw]`` with the arm as it is."""

    def __init__(self, validity: Validity, tail: Sequence[float]):
        self.validity = validity
        self.tail = list(tail)

    def __call__(self, head: Sequence[float]) -> bool:
        return self.validity([*head, *self.tail])

    def first_invalid(self, states: Sequence[Sequence[float]]) -> int | None:
        arr = np.asarray(states, float).reshape(len(states), -1)
        full = np.empty((len(arr), arr.shape[1] + len(self.tail)))
        full[:, : arr.shape[1]], full[:, arr.shape[1] :] = arr, self.tail
        return self.validity.first_invalid(full)
