"""The coordinator as the job service sees it: a long-lived runner that plans one job per call.

``make_runner()`` opens the worker pool once (local worker processes on loopback by default, or the
workers behind a router with ``connect``); every ``run()`` binds its job's scene to that pool, runs the
pipeline and writes the job's Rerun recording as it goes.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any

from services.coordinator.job import JobOutcome
from services.coordinator.pipeline import run_pipeline

if TYPE_CHECKING:
    from services.bus.pool import WorkerPool
    from services.coordinator.spec import JobSpec

log = logging.getLogger(__name__)


class PipelineRunner:
    """Runs jobs through :func:`run_pipeline` on a shared evaluator (pool or in-process)."""

    def __init__(
        self,
        *,
        workers: int | None = None,
        connect: str | None = None,
        deployment: str = "default",
        planner: str = "auto",
        security: Any | None = None,
        packages: tuple[str, ...] = (),
        worker_grace_s: float | None = None,
    ) -> None:
        self._stack = ExitStack()
        self._pool: WorkerPool | None = None
        self.planner = planner
        n = (os.cpu_count() or 1) if workers is None else workers
        if connect is not None or n > 0:
            from services.coordinator.evaluator_factory import worker_pool

            # local workers that die are started again (respawn); security: TLS and credentials for the
            # router; with connect, ``n`` is only how many workers the log calls ready: nothing waits for them
            self._pool = self._stack.enter_context(
                worker_pool(
                    workers=n,
                    connect=connect,
                    deployment=deployment,
                    respawn=True,
                    security=security,
                    packages=packages,
                    worker_grace_s=worker_grace_s,
                )
            )

    def _evaluator(self, job_id: str) -> Callable[[dict[str, Any]], Any]:
        pool = self._pool
        if pool is None:
            from services.coordinator.in_process_worlds import InProcessWorlds

            return InProcessWorlds()
        return lambda scene: pool.bind_job(job_id, scene)

    def run(
        self,
        job_id: str,
        spec: JobSpec,
        *,
        progress: Callable[[dict[str, Any]], None],
        cancel: threading.Event,
        recording_path: Path | None,
    ) -> JobOutcome:
        recorder = None
        if recording_path is not None:
            from services.recording import JobRecording

            recording_path.parent.mkdir(parents=True, exist_ok=True)
            recorder = JobRecording(recording_path, job_id)

        def report(p: dict[str, Any]) -> None:
            if self._pool is not None:
                p = {**p, "busy_workers": sum(1 for w in self._pool.workers() if w.get("in_flight", 0) > 0)}
            if recorder is not None and p.get("phase") == "search":
                for key in ("best_cost", "busy_workers"):
                    if p.get(key) is not None:
                        recorder.metric(key, p[key])
            progress(p)

        try:
            outcome = run_pipeline(
                spec,
                self._evaluator(job_id),
                progress=report,
                cancel=cancel,
                recorder=recorder,
                planner=self.planner,
            )
            if recorder is not None and outcome.status != "succeeded":
                recorder.failure("job", f"{outcome.status}: {outcome.reason}")
            return outcome
        finally:
            if recorder is not None:
                recorder.close()

    def workers(self) -> list[dict[str, Any]]:
        if self._pool is None:
            return [{"id": "in-process", "alive": True, "in_flight": 0, "concurrency": 1}]
        return self._pool.workers()

    def close(self) -> None:
        self._stack.close()


def make_runner(
    *,
    workers: int | None = None,
    connect: str | None = None,
    deployment: str = "default",
    security: Any | None = None,
    packages: tuple[str, ...] = (),
    worker_grace_s: float | None = None,
) -> PipelineRunner:
    """The production runner: ``workers`` local worker processes (default: CPU count; 0 = evaluate in the
    service's own process), or the workers of ``deployment`` behind the router at ``connect`` (with
    ``security``, a ``services.bus.config.BusSecurity``: TLS and credentials). ``worker_grace_s``: how long
    evaluations wait for a live worker before they fail (default: twice the workers' router grace)."""
    return PipelineRunner(
        workers=workers,
        connect=connect,
        deployment=deployment,
        security=security,
        packages=tuple(packages),
        worker_grace_s=worker_grace_s,
    )
