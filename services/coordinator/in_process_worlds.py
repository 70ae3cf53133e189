"""Stream evaluation in pybullet worlds inside this process (``etamp plan``, ``etamp serve --workers 0``): the
in-process evaluator. The other places streams run are local workers, worker processes this machine starts
(local_workers.py), and remote workers behind a router; "local" always means those processes, never this one.
"""

from __future__ import annotations

from typing import Any

from services.planner.in_process import InProcessEvaluator


class InProcessWorldEvaluator(InProcessEvaluator):
    """An InProcessEvaluator whose streams run in pybullet worlds of ``scene``: synchronous and
    deterministic with ``threads=0``, else one world per evaluation thread (domains.pybullet.backend)."""

    def __init__(self, scene: dict[str, Any], threads: int = 0) -> None:
        from domains.backends import WorldPool, get_backend

        self._worlds = WorldPool(scene, max(1, threads), backend=get_backend(str(scene.get("family"))))
        super().__init__(self._worlds.evaluate, workers=threads)

    def close(self) -> None:
        if self._pool is not None:  # the worlds close below: let running evaluations finish first
            self._pool.shutdown(wait=True, cancel_futures=True)
        super().close()
        self._worlds.close()
