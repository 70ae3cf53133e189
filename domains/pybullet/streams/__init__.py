"""Stream implementations (names and argument order: domains/CONTRACT.md).

Each stream is ``fn(world, state, inputs, rng, samples, seed) -> EvalResult``; the backend sets nothing:
the stream sets the state it needs (``world.set_state``) and overrides what its inputs pin down (the
body at the pose it reasons about, what is held during a holding motion).
"""

from domains.pybullet.streams.registry import STREAMS

__all__ = ["STREAMS"]
