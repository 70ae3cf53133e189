"""The pybullet + OMPL backend of the workers: builds a world from a scene, evaluates one stream request.

Failures (geometric or bad input) come back as ``EvalResult(ok=False, reason=...)``, never as exceptions.
A request with ``verify`` re-checks that earlier output in the request's state
(``domains/pybullet/streams/verify.py``).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pybullet as p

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
        rng = np.random.default_rng(request.seed)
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


class WorldPool:
    """``size`` worlds of one scene, so that ``evaluate`` may be called from ``size`` threads at once (a
    pybullet client must not be used by two threads). For ``InProcessEvaluator(pool.evaluate, workers=n)``
    use ``WorldPool(scene, n)``; with ``workers=0`` one world is enough.

    Determinism: every result depends only on (scene, state, stream, inputs, seed), except that OMPL's seed
    is process-global: two RRTConnect calls running at the same moment in two threads may draw from each
    other's generator. Use ``workers=0`` (or worker processes) for bit-reproducible runs.
    """

    def __init__(self, scene: dict[str, Any], size: int = 1, backend: Any | None = None):
        import queue

        self.backend = backend if backend is not None else PybulletBackend()
        self._free: queue.Queue[World] = queue.Queue()
        self._all = [self.backend.build_world(scene) for _ in range(max(1, size))]
        for w in self._all:
            self._free.put(w)

    def evaluate(self, request: EvalRequest) -> EvalResult:
        world = self._free.get()
        try:
            return self.backend.evaluate(world, request)
        finally:
            self._free.put(world)

    def close(self) -> None:
        for w in self._all:
            self.backend.close_world(w)
        self._all = []


__all__ = ["PybulletBackend", "SceneError", "WorldPool"]
