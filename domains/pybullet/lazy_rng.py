"""A stream's random generator, made when the stream first draws from it.

Every request gets ``np.random.default_rng(seed)``, but the motion streams and the tests draw nothing, and
making a generator costs about 27 us (the seed sequence and the bit generator): a tenth of a base motion.
The draws are the same: the generator is the one ``default_rng(seed)`` makes, only later.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np


class _Lazy:
    __slots__ = ("_rng", "_seed")

    def __init__(self, seed: int):
        self._seed = seed
        self._rng: np.random.Generator | None = None

    def __getattr__(self, name: str) -> Any:
        if self._rng is None:
            self._rng = np.random.default_rng(self._seed)
        return getattr(self._rng, name)


def lazy_rng(seed: int) -> np.random.Generator:
    """``np.random.default_rng(seed)``, made on its first use (attribute access: ``rng.uniform(...)``)."""
    return cast(np.random.Generator, _Lazy(seed))
