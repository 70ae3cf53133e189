"""What the job service needs from the coordinator: a ``JobRunner`` that runs one job to its outcome.

The queue (services.jobs.job_queue) and the API depend on this protocol only; the coordinator's runner meets
it structurally, without importing it. The production runner comes from
``services.coordinator.pipeline_runner.make_runner`` (or whatever ``Settings.runner_factory`` names),
imported when the service starts so that importing ``api`` never pulls in the planner, pybullet or Zenoh.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from services.coordinator.spec import JobOutcome, JobSpec

ProgressCallback = Callable[[dict[str, Any]], None]


@runtime_checkable
class JobRunner(Protocol):
    def run(
        self,
        job_id: str,
        spec: JobSpec,
        *,
        progress: ProgressCallback,
        cancel: threading.Event,
        recording_path: Path | None,
    ) -> JobOutcome:
        """Run one job (blocking). Call ``progress`` now and then; stop soon after ``cancel`` is set.
        May raise: the service records the job as failed with the exception's message."""
        ...

    def workers(self) -> list[dict[str, Any]]:
        """The worker pool as plain dicts (GET /workers)."""
        ...

    def close(self) -> None: ...


class RunnerUnavailable(RuntimeError):
    """The runner factory could not be imported or failed to build a runner; the message says why."""


def make_runner_from(
    factory: str,
    *,
    workers: int | None = None,
    connect: str | None = None,
    deployment: str = "default",
    **options: Any,
) -> JobRunner:
    """Import ``module:function`` and call it with the pool options (the production wiring); ``options``
    (e.g. ``security``, the Zenoh TLS and credentials) are passed on only when given."""
    module_name, _, func_name = factory.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise RunnerUnavailable(
            f"cannot import the job runner {factory!r} ({exc}); the coordinator must provide "
            f"{module_name.replace('.', '/')}.py with {func_name}(), or set ETAMP_RUNNER_FACTORY"
        ) from exc
    make = getattr(module, func_name, None)
    if not callable(make):
        raise RunnerUnavailable(f"{module_name} has no callable {func_name!r}")
    try:
        runner = make(workers=workers, connect=connect, deployment=deployment, **options)
    except Exception as exc:
        raise RunnerUnavailable(f"starting the job runner failed: {type(exc).__name__}: {exc}") from exc
    if not isinstance(runner, JobRunner):
        raise RunnerUnavailable(f"{factory} returned {type(runner).__name__}, which lacks run/workers/close")
    return runner
