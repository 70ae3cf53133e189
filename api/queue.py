"""The job queue: jobs wait in submission order; ``max_running`` slot threads run them with the runner.

The runner blocks, so each slot is a thread. The store is the truth: a job is taken off the queue only by
the conditional update queued -> running, and a queued job is cancelled by queued -> cancelled, so a
cancelled job never starts. Progress goes to SSE subscribers (throttled to ``event_interval_s``) and to
the store (every ``persist_interval_s``); the last one is saved with the outcome.
"""

from __future__ import annotations

import collections
import contextlib
import json
import logging
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from api.events import EventHub
from api.history import MAX_SAMPLES, MIN_INTERVAL_S, ProgressSampler, sample_of
from api.runner import JobRunner
from api.store import JobRecord, JobStore, to_json
from services.coordinator.spec import JobOutcome, JobSpec

log = logging.getLogger(__name__)

CANCELLED_REASON = "cancelled by request"


class JobNotFound(LookupError):
    pass


class JobFinished(RuntimeError):
    """The job already ended; the message says how."""


@dataclass
class _Live:
    """A running job's in-memory side: its cancel event and its newest progress."""

    cancel: threading.Event = field(default_factory=threading.Event)
    user_cancelled: bool = False
    progress: dict[str, Any] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)
    last_phase: Any = None
    unsent: bool = False  # progress newer than the last event
    unsaved: bool = False  # progress newer than the store's
    unsampled: bool = False  # progress newer than the last stored sample (api.history)
    sampler: ProgressSampler | None = None
    attempt: int = 0


class JobQueue:
    def __init__(
        self,
        store: JobStore,
        runner: JobRunner,
        hub: EventHub,
        *,
        max_running: int = 1,
        recordings_dir: Path | None = None,
        persist_interval_s: float = 1.0,
        event_interval_s: float = 0.2,
        progress_interval_s: float = MIN_INTERVAL_S,
        max_progress_samples: int = MAX_SAMPLES,
    ) -> None:
        self.store = store
        self.runner = runner
        self.hub = hub
        self.max_running = max_running
        self.recordings_dir = recordings_dir
        self.persist_interval_s = persist_interval_s
        self.event_interval_s = event_interval_s
        self.progress_interval_s = progress_interval_s
        self.max_progress_samples = max_progress_samples
        self._pending: collections.deque[str] = collections.deque()
        self._live: dict[str, _Live] = {}
        self._cond = threading.Condition()
        self._stopping = False
        self._threads: list[threading.Thread] = []
        self._stop_flush = threading.Event()
        self._flush_thread = threading.Thread(
            target=self._flusher, name="etamp-progress-flusher", daemon=True
        )

    # -- life cycle -------------------------------------------------------------------------------------

    def start(self) -> None:
        """Load the queued jobs from the store (oldest first) and start the slots."""
        with self._cond:
            self._pending.extend(self.store.ids_in_state("queued"))
        if self.recordings_dir is not None:
            self.recordings_dir.mkdir(parents=True, exist_ok=True)
        for i in range(self.max_running):
            t = threading.Thread(target=self._slot, name=f"etamp-job-slot-{i}", daemon=True)
            t.start()
            self._threads.append(t)
        self._flush_thread.start()

    def stop(self, timeout: float = 10.0) -> None:
        """Stop taking jobs and ask running ones to stop. Jobs that do not finish with a result stay
        'running' in the store, and the next start applies the on-restart policy to them."""
        with self._cond:
            self._stopping = True
            for live in self._live.values():
                live.cancel.set()
            self._cond.notify_all()
        deadline = time.monotonic() + timeout
        for t in self._threads:
            t.join(max(0.0, deadline - time.monotonic()))
        self._stop_flush.set()
        if self._flush_thread.is_alive():
            self._flush_thread.join(1.0)
        alive = [t.name for t in self._threads if t.is_alive()]
        if alive:
            log.warning("job slots still busy at shutdown: %s (their jobs resume per --on-restart)", alive)

    # -- requests ---------------------------------------------------------------------------------------

    def submit(self, spec: JobSpec) -> JobRecord:
        job_id = uuid.uuid4().hex[:16]
        with self._cond:
            record = self.store.create(job_id, spec.model_dump(mode="json"), time.time())
            self._pending.append(job_id)
            self._cond.notify()
        return record

    def cancel(self, job_id: str) -> JobRecord:
        """Cancel a queued job (it never starts) or signal a running one; raises JobNotFound/JobFinished."""
        with self._cond:
            record = self.store.get(job_id)
            if record is None:
                raise JobNotFound(job_id)
            if record.state == "queued":
                if self.store.finish(
                    job_id, "cancelled", time.time(), reason=CANCELLED_REASON, from_states=("queued",)
                ):
                    with contextlib.suppress(ValueError):
                        self._pending.remove(job_id)
                    self.hub.publish(job_id, "end", {"state": "cancelled"})
            elif record.state == "running":
                live = self._live.get(job_id)
                if live is not None:
                    live.user_cancelled = True
                    live.cancel.set()
            else:
                raise JobFinished(
                    f"job {job_id} already {record.state}; only queued or running jobs can be cancelled"
                )
        record = self.store.get(job_id)
        assert record is not None
        return record

    def live_progress(self, job_id: str) -> dict[str, Any] | None:
        live = self._live.get(job_id)
        if live is None:
            return None
        with live.lock:
            return dict(live.progress)

    def cancel_requested(self, job_id: str) -> bool:
        live = self._live.get(job_id)
        return bool(live and live.user_cancelled)

    def counts(self) -> dict[str, int]:
        with self._cond:
            return {"queued": len(self._pending), "running": len(self._live)}

    # -- the slots --------------------------------------------------------------------------------------

    def _slot(self) -> None:
        while True:
            with self._cond:
                while not self._pending and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                job_id = self._pending.popleft()
                if not self.store.mark_running(job_id, time.time()):
                    continue  # cancelled (or removed) while it waited
                live = self._live[job_id] = _Live()
            try:
                self._run(job_id, live)
            except Exception:  # never lose a job or a slot to a bug here
                log.exception("job %s: unexpected error in the job slot", job_id)
                try:
                    self.store.finish(
                        job_id, "failed", time.time(), reason="internal error in the job service; see its log"
                    )
                    self.hub.publish(job_id, "end", {"state": "failed"})
                except Exception:  # the store is gone (shutdown): the job stays 'running' for --on-restart
                    log.exception("job %s: could not record the failure", job_id)
            finally:
                with self._cond:
                    self._live.pop(job_id, None)

    def _run(self, job_id: str, live: _Live) -> None:
        record = self.store.get(job_id)
        assert record is not None
        self.hub.publish(job_id, "state", {"state": "running", "started_at": record.started_at})
        try:
            spec = JobSpec.model_validate(record.spec)
        except ValidationError as exc:
            self.store.finish(
                job_id, "failed", time.time(), reason=f"the stored job is no longer valid: {exc}"
            )
            self.hub.publish(job_id, "end", {"state": "failed"})
            return
        with live.lock:
            live.attempt = record.attempts
            live.sampler = ProgressSampler(
                spec.budget_s, min_interval_s=self.progress_interval_s, max_samples=self.max_progress_samples
            )
        recording = self.recordings_dir / f"{job_id}.rrd" if self.recordings_dir is not None else None
        outcome = self._call_runner(job_id, spec, live, recording)

        with live.lock:
            progress = dict(live.progress)
        if live.cancel.is_set() and not live.user_cancelled and outcome.status != "succeeded":
            # stopped by shutdown, not by a user: leave it 'running' for the on-restart policy
            self.store.save_progress(job_id, progress)
            log.info("job %s: stopped by shutdown; it resumes per --on-restart", job_id)
            return
        state = outcome.status
        reason = outcome.reason
        if live.user_cancelled and state != "succeeded":
            state, reason = "cancelled", reason or CANCELLED_REASON
        elif state == "failed" and not reason:
            reason = "the planner failed without giving a reason; see the service log"
        if progress:  # the run's last report closes its curve (and, like every sample, is an event)
            seq = self.store.append_progress(job_id, live.attempt, sample_of(progress))
            self.hub.publish(job_id, "progress", json.loads(to_json(progress)), event_id=seq)
        self.store.finish(
            job_id,
            state,
            time.time(),
            reason=reason,
            plan=outcome.plan,
            stats=outcome.stats,
            summary=plan_summary(outcome),
            progress=progress,
        )
        self.hub.publish(job_id, "end", {"state": state})

    def _call_runner(self, job_id: str, spec: JobSpec, live: _Live, recording: Path | None) -> JobOutcome:
        def progress(update: dict[str, Any]) -> None:
            try:
                self._on_progress(job_id, live, update)
            except Exception:  # a progress report must never break the run
                log.exception("job %s: bad progress report %r", job_id, update)

        try:
            result = self.runner.run(
                job_id, spec, progress=progress, cancel=live.cancel, recording_path=recording
            )
        except Exception as exc:
            log.exception("job %s: the runner raised", job_id)
            return JobOutcome(status="failed", reason=str(exc) or type(exc).__name__)
        if isinstance(result, JobOutcome):
            return result
        try:
            return JobOutcome.model_validate(result)
        except ValidationError as exc:
            log.error("job %s: the runner returned an invalid outcome: %s", job_id, exc)
            return JobOutcome(status="failed", reason=f"the coordinator returned an invalid outcome: {exc}")

    def _on_progress(self, job_id: str, live: _Live, update: dict[str, Any]) -> None:
        """Runs on the runner's thread: cheap. A new phase is sent at once; the rest by the flusher."""
        with live.lock:
            live.progress.update(update)
            live.unsaved = True
            live.unsampled = True
            phase = live.progress.get("phase")
            if phase == live.last_phase:
                live.unsent = True
                return
            live.last_phase, live.unsent = phase, False
            snapshot = dict(live.progress)
        self.hub.publish(job_id, "progress", json.loads(to_json(snapshot)))

    def _flusher(self) -> None:
        """Sends the newest progress every event_interval_s and saves it every persist_interval_s, so a
        runner that reports 1000 times a second costs neither 1000 events nor 1000 writes."""
        tick = max(0.02, min(self.event_interval_s, self.persist_interval_s))
        last_save = time.monotonic()
        while not self._stop_flush.wait(tick):
            save = time.monotonic() - last_save >= self.persist_interval_s
            if save:
                last_save = time.monotonic()
            with self._cond:
                lives = list(self._live.items())
            now = time.monotonic()
            for job_id, live in lives:
                with live.lock:
                    send, live.unsent = live.unsent, False
                    store, live.unsaved = save and live.unsaved, live.unsaved and not save
                    sample = live.unsampled and live.sampler is not None and live.sampler.due(now)
                    if sample:
                        live.unsampled = False
                        live.sampler.take(now)  # type: ignore[union-attr]
                    snapshot = dict(live.progress) if send or store or sample else None
                try:
                    # a stored sample's seq is the id of the event that carries it (SSE Last-Event-ID)
                    event_id = self.store.append_progress(job_id, live.attempt, sample_of(snapshot)) if sample else None
                    if send or sample:
                        self.hub.publish(job_id, "progress", json.loads(to_json(snapshot)), event_id=event_id)
                    if store:
                        self.store.save_progress(job_id, snapshot)
                except Exception:  # keep flushing the other jobs
                    log.exception("job %s: saving progress failed", job_id)


def plan_summary(outcome: JobOutcome) -> dict[str, Any]:
    """Cost and length of the plan, kept beside it so listings need not load plans.

    The plan file's layout belongs to the coordinator; this reads ``cost`` and ``actions`` when present and
    falls back to the outcome's ``stats`` (``best_cost``)."""
    plan = outcome.plan or {}
    summary: dict[str, Any] = {}
    cost = plan.get("cost", outcome.stats.get("best_cost"))
    if isinstance(cost, int | float) and not isinstance(cost, bool):
        summary["cost"] = cost
    actions = plan.get("actions")
    if isinstance(actions, list):
        summary["actions"] = len(actions)
    if outcome.status == "succeeded" and outcome.warning:
        summary["warning"] = outcome.warning  # kept beside cost and length: listings and views show it
    return summary
