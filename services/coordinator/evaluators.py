"""Where a job's streams are evaluated: in this process, on local worker processes, or on remote workers."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from services.planner.evaluation import StreamEvaluator

EvaluatorFactory = Callable[[dict[str, Any]], StreamEvaluator]


@contextmanager
def evaluator_factory(*, workers: int = 0, connect: str | None = None, deployment: str = "default") -> Iterator[EvaluatorFactory]:
    """Yield ``scene -> evaluator``. ``workers=0`` and no ``connect``: in-process, synchronous and
    deterministic. Otherwise a Zenoh worker pool (started here for ``workers`` local processes)."""
    if connect is None and workers == 0:
        from services.coordinator.local import LocalWorldEvaluator

        yield lambda scene: LocalWorldEvaluator(scene)
        return
    raise NotImplementedError("worker pools arrive with the bus")
