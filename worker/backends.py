"""Which code evaluates the streams of a family, looked up by the scene's ``family``.

A backend builds a world from a scene (heavy, cached by the worker per job) and evaluates one stream
request against it. Backends are imported lazily so a worker for one family never loads another's deps.
"""

from __future__ import annotations

import importlib
from typing import Any, Protocol

from services.planner.evaluation import EvalRequest, EvalResult


class WorldBackend(Protocol):
    def build_world(self, scene: dict[str, Any]) -> Any:
        """Build the evaluation world of a scene (e.g. a pybullet client with the bodies loaded)."""
        ...

    def evaluate(self, world: Any, request: EvalRequest) -> EvalResult:
        """Evaluate one stream in ``request.state``; failures are results, never exceptions."""
        ...

    def close_world(self, world: Any) -> None: ...


# family -> "module:Class"
BACKENDS: dict[str, str] = {
    "transport": "worker.pybullet_backend:PybulletBackend",
    "cook": "worker.pybullet_backend:PybulletBackend",
    "regrasp": "worker.pybullet_backend:PybulletBackend",
    "custom": "worker.pybullet_backend:PybulletBackend",
    "package": "domains.package_eval:PackageBackend",  # a domain package's streams (domains/package.py)
    "sleep": "worker.sleep_backend:SleepBackend",  # CPU-free test streams (dispatch benchmark, fault tests)
}

_instances: dict[str, WorldBackend] = {}


def get_backend(family: str) -> WorldBackend:
    if family not in BACKENDS:
        raise KeyError(f"unknown family {family!r}; known: {', '.join(sorted(BACKENDS))}")
    spec = BACKENDS[family]
    if spec not in _instances:
        module, cls = spec.split(":")
        _instances[spec] = getattr(importlib.import_module(module), cls)()
    return _instances[spec]
