"""The toy family as a worker backend (``domains/backends.py``'s ``WorldBackend``), so the distributed
path (Zenoh workers) can be exercised without pybullet. Register it as
``"toy": "domains.toy.backend:ToyBackend"``."""

from __future__ import annotations

from typing import Any

from services.planner.evaluation import EvalRequest, EvalResult

from .streams import make_evaluate
from .world import ToyWorld


class ToyBackend:
    def build_world(self, scene: dict[str, Any]) -> Any:
        world = ToyWorld.from_json(scene)
        return world, make_evaluate(world)

    def evaluate(self, world: Any, request: EvalRequest) -> EvalResult:
        try:
            return world[1](request)
        except Exception as exc:  # failures are results, never exceptions
            return EvalResult(ok=False, reason=f"{request.stream} raised {type(exc).__name__}: {exc}")

    def close_world(self, world: Any) -> None:
        return None
