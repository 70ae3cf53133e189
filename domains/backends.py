"""Which code evaluates the streams of a family, looked up by the scene's ``family`` (in the one table,
``domains.families.DOMAINS``).

A backend builds a world from a scene (heavy, cached by the worker per job) and evaluates one stream
request against it. Backends are imported lazily so a worker for one family never loads another's deps.
"""

from __future__ import annotations

import importlib
from typing import Any, Protocol

from domains.families import DOMAINS, PYBULLET
from services.planner.evaluation import EvalRequest, EvalResult


class WorldBackend(Protocol):
    def build_world(self, scene: dict[str, Any]) -> Any:
        """Build the evaluation world of a scene (e.g. a pybullet client with the bodies loaded)."""
        ...

    def evaluate(self, world: Any, request: EvalRequest) -> EvalResult:
        """Evaluate one stream in ``request.state``; failures are results, never exceptions."""
        ...

    def close_world(self, world: Any) -> None: ...


# family -> "module:Class": the built-in families and custom scenes by their scenes (pybullet), a domain
# package's streams (domains/package.py), CPU-free test streams (dispatch benchmark, fault tests)
BACKENDS: dict[str, str] = {name: d.backend for name, d in DOMAINS.items()}
__all__ = ["BACKENDS", "PYBULLET", "WorldBackend", "WorldPool", "get_backend"]

_instances: dict[str, WorldBackend] = {}


def get_backend(family: str) -> WorldBackend:
    if family not in BACKENDS:
        raise KeyError(f"unknown family {family!r}; known: {', '.join(sorted(BACKENDS))}")
    spec = BACKENDS[family]
    if spec not in _instances:
        module, cls = spec.split(":")
        _instances[spec] = getattr(importlib.import_module(module), cls)()
    return _instances[spec]


class WorldPool:
    """``size`` worlds of one scene built by ``backend``, so that ``evaluate`` may be called from ``size``
    threads at once (a pybullet client must not be used by two threads). For
    ``InProcessEvaluator(pool.evaluate, workers=n)`` use ``WorldPool(scene, n, backend)``; with
    ``workers=0`` one world is enough.

    Determinism: every result depends only on (scene, state, stream, inputs, seed), except that OMPL's seed
    is process-global: two RRTConnect calls running at the same moment in two threads may draw from each
    other's generator. Use ``workers=0`` (or worker processes) for bit-reproducible runs.
    """

    def __init__(self, scene: dict[str, Any], size: int, backend: WorldBackend, world: Any = None) -> None:
        """``world``: a world of ``scene`` built already (``size`` 1), used instead of building one and left
        to its owner to close."""
        import queue

        if world is not None and size != 1:
            raise ValueError(f"a given world makes a pool of one, not {size}")
        self.backend = backend
        self._free: queue.Queue[Any] = queue.Queue()
        self._all = [self.backend.build_world(scene) for _ in range(max(1, size))] if world is None else []
        for w in self._all if world is None else [world]:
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
