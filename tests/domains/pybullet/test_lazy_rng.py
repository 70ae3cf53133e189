"""A stream's generator, made when first drawn from, draws what ``default_rng(seed)`` draws."""

from __future__ import annotations

import numpy as np

from domains.pybullet.lazy_rng import lazy_rng


def test_the_draws_are_default_rngs() -> None:
    lazy, eager = lazy_rng(42), np.random.default_rng(42)
    assert lazy.uniform(-1, 1, 5).tolist() == eager.uniform(-1, 1, 5).tolist()
    assert lazy.permutation(9).tolist() == eager.permutation(9).tolist()
    assert float(lazy.choice([0.0, 1.5, 3.0])) == float(eager.choice([0.0, 1.5, 3.0]))


def test_nothing_is_made_until_a_draw() -> None:
    lazy = lazy_rng(7)
    assert object.__getattribute__(lazy, "_rng") is None
    lazy.integers(10)
    assert isinstance(object.__getattribute__(lazy, "_rng"), np.random.Generator)
