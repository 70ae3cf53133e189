"""Stream evaluation in pybullet worlds inside this process (``etamp plan``, ``etamp serve --workers 0``): the
in-process evaluator. The other places streams run are local workers, worker processes this machine starts
(local_workers.py), and remote workers behind a router; "local" always means those processes, never this one.
"""

from __future__ import annotations

from typing import Any

from services.planner.in_process import InProcessEvaluator


class InProcessWorldEvaluator(InProcessEvaluator):
    """An InProcessEvaluator whose streams run in pybullet worlds of ``scene``: synchronous and
    deterministic with ``threads=0``, else one world per evaluation thread (domains.pybullet.backend).
    ``world``: with ``threads=0``, a world of ``scene`` built already (a prepared job's) to evaluate in
    instead of building one; it stays its owner's (this evaluator does not close it)."""

    def __init__(self, scene: dict[str, Any], threads: int = 0, world: Any = None) -> None:
        from domains.backends import WorldPool, get_backend

        if world is not None and threads:
            raise ValueError("a prepared world serves one thread: give it with threads=0")
        backend = get_backend(str(scene.get("family")))
        self._worlds = WorldPool(scene, max(1, threads), backend=backend, world=world)
        super().__init__(self._worlds.evaluate, workers=threads)

    def close(self) -> None:
        if self._pool is not None:  # the worlds close below: let running evaluations finish first
            self._pool.shutdown(wait=True, cancel_futures=True)
        super().close()
        self._worlds.close()


class InProcessWorlds:
    """The in-process evaluator factory: ``factory(scene)`` builds the scene's world;
    ``factory.prepared(job)`` evaluates in the world the job's preparation built (a domain package's
    PackageWorld: its pybullet scene is not loaded twice), or builds one where it built none. One thread:
    the search's, which also asks that world for the model's discrete choices."""

    def __call__(self, scene: dict[str, Any]) -> InProcessWorldEvaluator:
        return InProcessWorldEvaluator(scene)

    def prepared(self, job: Any) -> InProcessWorldEvaluator:
        return InProcessWorldEvaluator(job.scene_dict, world=getattr(job, "world", None))
