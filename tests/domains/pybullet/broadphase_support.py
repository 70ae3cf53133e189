"""Shared by the broad-phase tests: what a :class:`Validity` clears without the full check must pass it."""

from __future__ import annotations

import numpy as np

from domains.pybullet.validity import Validity
from domains.pybullet.world import World


def _full(world: World, valid: Validity, q: np.ndarray) -> str | None:
    """The full check in every mode of ``valid``, from a fresh object (no memo, no broad phase)."""
    return Validity(world, valid.moving, valid.modes).check(q.tolist())


def assert_cleared_states_pass(world: World, valid: Validity, start: list[float], states: np.ndarray) -> int:
    assert valid.check(start) is None  # one full check that passes settles what never changes
    cleared = valid.cleared(states)
    for q in states[cleared]:
        hit = _full(world, valid, q)
        assert hit is None, f"cleared without the full check but collides: {hit} at {q.tolist()}"
    return int(cleared.sum())
