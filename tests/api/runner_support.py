"""A deterministic stand-in for the coordinator, for testing the service's queue, store, events and cancel
logic without the planner. It follows the JobRunner contract: reports progress in steps, stops soon after
``cancel`` is set, honours the budget, and writes a recording file. The real coordinator replaces it in
the end-to-end tests (swap the ``runner`` fixture).
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any

from services.coordinator.spec import JobOutcome, JobSpec


class ScriptedRunner:
    def __init__(
        self,
        *,
        steps: int = 5,
        step_s: float = 0.01,
        raise_seeds: frozenset[int] = frozenset(),
        fail_seeds: frozenset[int] = frozenset(),
        warn_seeds: frozenset[int] = frozenset(),
    ) -> None:
        self.steps = steps
        self.step_s = step_s
        self.raise_seeds = raise_seeds  # spec.seed values whose run raises
        self.fail_seeds = fail_seeds  # spec.seed values whose run fails with a reason
        self.warn_seeds = warn_seeds  # spec.seed values whose run succeeds with an early-stop warning
        self.hold: threading.Event | None = None  # when set to an Event, runs wait for it before finishing
        self.started: list[str] = []
        self.cancelled: list[str] = []
        self.running = 0
        self.max_seen_running = 0
        self._lock = threading.Lock()
        self.closed = False
        self.run_log: Path | None = None

    def run(
        self,
        job_id: str,
        spec: JobSpec,
        *,
        progress: Any,
        cancel: threading.Event,
        recording_path: Path | None,
    ) -> JobOutcome:
        if self.run_log is not None:
            with open(self.run_log, "a") as f:  # one short append per line: atomic between processes
                f.write(f"{os.getpid()} {job_id}\n")
        with self._lock:
            self.started.append(job_id)
            self.running += 1
            self.max_seen_running = max(self.max_seen_running, self.running)
        try:
            return self._run(job_id, spec, progress, cancel, recording_path)
        finally:
            with self._lock:
                self.running -= 1

    def _run(self, job_id, spec, progress, cancel, recording_path) -> JobOutcome:
        t0 = time.monotonic()
        if spec.seed in self.raise_seeds:
            raise RuntimeError(f"scripted failure for seed {spec.seed}")
        progress({"phase": "skeletons", "skeletons_tried": 0, "elapsed_s": 0.0})
        for i in range(1, self.steps + 1):
            if cancel.wait(self.step_s):
                with self._lock:
                    self.cancelled.append(job_id)
                return JobOutcome(status="cancelled", stats={"iterations": i - 1})
            elapsed = time.monotonic() - t0
            if elapsed > spec.budget_s:
                return JobOutcome(
                    status="failed", reason=f"budget of {spec.budget_s} s exhausted after {i} iterations"
                )
            progress(
                {
                    "phase": "search",
                    "iterations": i,
                    "tree_nodes": 3 * i,
                    "evaluations": 7 * i,
                    "skeletons_tried": min(i, spec.k),
                    "best_cost": None if i < self.steps else 10.0 + spec.seed,
                    "elapsed_s": round(elapsed, 3),
                    "busy_workers": 1,
                    "custom_metric": i * i,  # an unknown key: must be passed through
                }
            )
        hold = self.hold
        while hold is not None and not hold.wait(0.01):
            if cancel.is_set():
                with self._lock:
                    self.cancelled.append(job_id)
                return JobOutcome(status="cancelled")
            if time.monotonic() - t0 > spec.budget_s:
                return JobOutcome(status="failed", reason=f"budget of {spec.budget_s} s exhausted")
        if spec.seed in self.fail_seeds:
            return JobOutcome(status="failed", reason="no skeleton reached the goal; raise k or the budget")
        if recording_path is not None:
            recording_path.write_bytes(recording_bytes(job_id))
        actions = [
            {"name": "move_free"},
            {"name": "pick", "args": ["body1"]},
            {"name": "place", "args": ["body1"]},
        ]
        plan = {"task": spec.task.model_dump(mode="json"), "actions": actions, "cost": 10.0 + spec.seed}
        warning = "stopped early: the workers became unreachable" if spec.seed in self.warn_seeds else None
        return JobOutcome(
            status="succeeded",
            plan=plan,
            stats={"best_cost": 10.0 + spec.seed, "iterations": self.steps},
            warning=warning,
        )

    def workers(self) -> list[dict[str, Any]]:
        return [{"id": "scripted-0", "host": "localhost", "busy": self.running, "alive": True}]

    def close(self) -> None:
        self.closed = True


def recording_bytes(job_id: str) -> bytes:
    """Opaque stand-in bytes: the service serves a recording file without reading it."""
    return b"scripted recording of " + job_id.encode() + bytes(range(256))


def make_runner(
    *, workers: int | None = None, connect: str | None = None, deployment: str = "default"
) -> ScriptedRunner:
    """The factory ``etamp serve --runner-factory tests.api.runner_support:make_runner`` uses in the
    restart tests; ETAMP_TEST_STEPS / ETAMP_TEST_STEP_S set the duration of each job, and
    ETAMP_TEST_RUN_LOG names a file that gets one line "<pid> <job id>" per run started (so tests of several
    coordinator processes see which process ran what, and how often)."""
    runner = ScriptedRunner(
        steps=int(os.environ.get("ETAMP_TEST_STEPS", "5")),
        step_s=float(os.environ.get("ETAMP_TEST_STEP_S", "0.01")),
    )
    log_path = os.environ.get("ETAMP_TEST_RUN_LOG")
    if log_path:
        runner.run_log = Path(log_path)
    hold_file = os.environ.get("ETAMP_TEST_HOLD_FILE")
    if hold_file:
        runner.hold = FileHold(Path(hold_file))  # an Event's wait() is all it needs
    return runner


class FileHold:
    """``hold`` across processes: runs wait after their steps until the test creates the file."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def wait(self, timeout: float) -> bool:
        time.sleep(timeout)
        return self.path.exists()
