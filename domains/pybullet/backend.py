"""The pybullet + OMPL backend of the workers: builds a world from a scene, evaluates one stream request.

Failures (geometric or bad input) come back as ``EvalResult(ok=False, reason=...)``, never as exceptions.
A request with ``verify`` re-checks that earlier output in the request's state
(``domains/pybullet/streams/verify.py``).
"""

from __future__ import annotations

import time
from typing import Any

import pybullet as p

from domains import backends
from domains.pybullet.lazy_rng import lazy_rng
from domains.pybullet.streams import STREAMS
from domains.pybullet.streams.verify import verify
from domains.pybullet.world import World
from domains.scene import SceneError, parse_scene
from services.planner.evaluation import EvalRequest, EvalResult


class PybulletBackend:
    def build_world(self, scene: dict[str, Any]) -> World:
        """Raises SceneError (a ValueError) with a readable message for an invalid scene."""
        return World(parse_scene(scene))

    def evaluate(self, world: World, request: EvalRequest) -> EvalResult:
        start = time.perf_counter()
        fn = STREAMS.get(request.stream)
        if fn is None:
            return EvalResult(
                False, reason=f"unknown stream {request.stream!r}; known: {', '.join(sorted(STREAMS))}"
            )
        rng = lazy_rng(request.seed)
        try:
            if request.verify is not None:  # re-check an earlier output in this state
                result = verify(world, request)
            else:
                result = fn(
                    world, request.state, list(request.inputs), rng, max(1, request.samples), request.seed
                )
        except (KeyError, TypeError, ValueError, IndexError, p.error) as exc:  # malformed inputs or state
            result = EvalResult(
                False, reason=f"{request.stream}: bad inputs or state ({type(exc).__name__}: {exc})"
            )
        result.elapsed_s = time.perf_counter() - start
        return result

    def close_world(self, world: World) -> None:
        world.close()


class WorldPool(backends.WorldPool):
    """:class:`domains.backends.WorldPool` of pybullet worlds (the default backend here)."""

    def __init__(self, scene: dict[str, Any], size: int = 1, backend: Any | None = None):
        super().__init__(scene, size, backend if backend is not None else PybulletBackend())


__all__ = ["PybulletBackend", "SceneError", "WorldPool"]
