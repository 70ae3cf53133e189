"""Stream evaluation inside this process: one pybullet world per evaluation thread (``etamp plan``)."""

from __future__ import annotations

import threading
from typing import Any

from services.planner.evaluation import EvalRequest, EvalResult
from services.planner.evaluators import InProcessEvaluator


class LocalWorldEvaluator(InProcessEvaluator):
    """An InProcessEvaluator whose streams run in pybullet worlds built from ``scene``.

    pybullet clients are not shared between threads: each evaluation thread builds its own world lazily.
    """

    def __init__(self, scene: dict[str, Any], threads: int = 0) -> None:
        from worker.backends import get_backend

        self._backend = get_backend(scene["family"] if scene["family"] != "custom" else "custom")
        self._scene = scene
        self._local = threading.local()
        self._worlds: list[Any] = []
        self._lock = threading.Lock()
        super().__init__(self._evaluate_here, workers=threads)

    def _world(self) -> Any:
        world = getattr(self._local, "world", None)
        if world is None:
            world = self._backend.build_world(self._scene)
            self._local.world = world
            with self._lock:
                self._worlds.append(world)
        return world

    def _evaluate_here(self, request: EvalRequest) -> EvalResult:
        return self._backend.evaluate(self._world(), request)

    def close(self) -> None:
        if self._pool is not None:  # worlds are closed below: let running evaluations finish first
            self._pool.shutdown(wait=True, cancel_futures=True)
        super().close()
        with self._lock:
            for world in self._worlds:
                self._backend.close_world(world)
            self._worlds.clear()
