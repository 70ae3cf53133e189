"""A coordinator's job slots: ``max_running`` threads that claim queued jobs from the store and run them.

The same slots run inside ``etamp serve`` (the embedded coordinator) and in every ``etamp coordinator``
process. The store is the truth: a slot takes a job only by the store's claim (oldest first; two claims
never get the same job), holds a lease on it that the keeper thread renews every ``lease_s / 3`` seconds,
and writes progress and the outcome fenced by its coordinator id and attempt, so a coordinator that lost
the lease (cut off from the database long enough for another to take the job over) cannot overwrite the
new run. The keeper also hears of cancels (a signal, and the durable flag at each renewal), sends the
coordinator's heartbeat and sweeps expired leases of dead coordinators (re-queued, or failed after
``max_attempts`` starts).

Progress goes to the store's ``events`` signal (throttled to ``event_interval_s``; every API process
passes it to its SSE streams) and to the store itself (every ``persist_interval_s``); the last one is
saved with the outcome. On stop, running jobs are asked to stop; one that does not end with a result is
given back to the queue at once on a shared store (another coordinator resumes it) or, on the embedded
SQLite store, left 'running' for the next start's ``--on-restart`` policy.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict

from pydantic import ValidationError

from api.history import MAX_SAMPLES, MIN_INTERVAL_S, ProgressSampler, sample_of
from api.runner_protocol import JobRunner
from api.settings import Settings
from api.store import (
    CANCELLED_REASON,
    CoordinatorInfo,
    JobRecord,
    JobState,
    JobStore,
    StoreUnavailable,
    to_json,
)
from services.coordinator.spec import JobOutcome, JobSpec

log = logging.getLogger(__name__)

__all__ = ["CANCELLED_REASON", "JobQueue", "plan_summary", "queue_from_settings", "recording_name"]

DEFAULT_LEASE_S = 10.0
DEFAULT_MAX_ATTEMPTS = 3


def new_coordinator_id() -> str:
    return f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:4]}"


def recording_name(job_id: str, attempt: int) -> str:
    """The first run writes ``<job>.rrd``; a re-run writes its own file, so a lost coordinator still
    writing the old one never mixes two runs in one file."""
    return f"{job_id}.rrd" if attempt <= 1 else f"{job_id}.{attempt}.rrd"


@dataclass
class _Live:
    """A running job's in-memory side: its cancel event, its lease and its newest progress."""

    attempt: int
    lease_deadline: float  # monotonic time at which the lease surely ran out without a renewal
    cancel: threading.Event = field(default_factory=threading.Event)
    user_cancelled: bool = False
    lost: bool = False  # the lease is gone: another coordinator may run the job now; write nothing
    progress: dict[str, Any] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)
    last_phase: Any = None
    unsent: bool = False  # progress newer than the last event
    unsaved: bool = False  # progress newer than the store's
    unsampled: bool = False  # progress newer than the last stored sample (api.history)
    sampler: ProgressSampler | None = None


class _Fence(TypedDict):
    """The store writes of a job's attempt: refused once another coordinator or attempt holds the job."""

    coordinator: str
    attempt: int


class JobQueue:
    def __init__(
        self,
        store: JobStore,
        runner: JobRunner,
        *,
        coordinator_id: str | None = None,
        max_running: int = 1,
        recordings_dir: Path | None = None,
        persist_interval_s: float = 1.0,
        event_interval_s: float = 0.2,
        lease_s: float = DEFAULT_LEASE_S,
        max_attempts: int = DEFAULT_MAX_ATTEMPTS,
        poll_interval_s: float = 1.0,
        progress_interval_s: float = MIN_INTERVAL_S,
        max_progress_samples: int = MAX_SAMPLES,
    ) -> None:
        self.store = store
        self.runner = runner
        self.id = coordinator_id or new_coordinator_id()
        self.max_running = max_running
        self.recordings_dir = recordings_dir
        self.persist_interval_s = persist_interval_s
        self.event_interval_s = event_interval_s
        self.lease_s = lease_s
        self.max_attempts = max_attempts
        self.poll_interval_s = poll_interval_s
        self.progress_interval_s = progress_interval_s
        self.max_progress_samples = max_progress_samples
        self.started_at = time.time()
        self._live: dict[str, _Live] = {}
        self._cond = threading.Condition()
        self._wakes = 0  # bumped by each "a job is queued" signal
        self._stopping = False
        self._threads: list[threading.Thread] = []
        self._stop_helpers = threading.Event()
        self._helpers = [
            threading.Thread(target=self._flusher, name="etamp-progress-flusher", daemon=True),
            threading.Thread(target=self._keeper, name="etamp-lease-keeper", daemon=True),
        ]
        self._unsubscribe: list[Any] = []

    # -- life cycle -------------------------------------------------------------------------------------

    def start(self) -> None:
        if self.recordings_dir is not None:
            self.recordings_dir.mkdir(parents=True, exist_ok=True)
        notifier = self.store.notifier
        self._unsubscribe = [
            notifier.subscribe("jobs", lambda _payload: self._wake()),
            notifier.subscribe("cancel", self._on_cancel_signal),
            notifier.subscribe("reconnected", lambda _payload: self._wake()),
        ]
        self._heartbeat()
        for i in range(self.max_running):
            t = threading.Thread(target=self._slot, name=f"etamp-job-slot-{i}", daemon=True)
            t.start()
            self._threads.append(t)
        for t in self._helpers:
            t.start()

    def stop(self, timeout: float = 10.0) -> None:
        """Stop taking jobs and ask running ones to stop; see the module's docstring for what happens to
        jobs that do not finish with a result."""
        with self._cond:
            self._stopping = True
            for live in self._live.values():
                live.cancel.set()
            self._cond.notify_all()
        deadline = time.monotonic() + timeout
        for t in self._threads:
            t.join(max(0.0, deadline - time.monotonic()))
        self._stop_helpers.set()
        for t in self._helpers:
            if t.is_alive():
                t.join(2.0)
        for unsubscribe in self._unsubscribe:
            unsubscribe()
        alive = [t.name for t in self._threads if t.is_alive()]
        if alive:
            log.warning(
                "job slots still busy at shutdown: %s (their jobs resume once their lease ends, or "
                "per --on-restart)",
                alive,
            )
        try:
            self.store.remove_coordinator(self.id)
        except Exception as exc:
            log.warning("could not remove coordinator %s from the store: %s", self.id, exc)

    # -- what the embedded API reads --------------------------------------------------------------------

    def live_progress(self, job_id: str) -> dict[str, Any] | None:
        live = self._live.get(job_id)
        if live is None:
            return None
        with live.lock:
            return dict(live.progress)

    def running(self) -> list[str]:
        with self._cond:
            return list(self._live)

    def info(self) -> CoordinatorInfo:
        try:
            workers = json.loads(to_json(self.runner.workers()))
        except Exception as exc:  # the heartbeat goes on; /workers says the pool is unreadable
            log.warning("reading the worker pool for the heartbeat failed: %s", exc)
            workers = []
        return CoordinatorInfo(
            id=self.id,
            host=socket.gethostname(),
            pid=os.getpid(),
            started_at=self.started_at,
            max_running=self.max_running,
            running=self.running(),
            workers=workers,
        )

    # -- signals ----------------------------------------------------------------------------------------

    def _wake(self) -> None:
        with self._cond:
            self._wakes += 1
            self._cond.notify_all()

    def _on_cancel_signal(self, payload: dict[str, Any]) -> None:
        live = self._live.get(str(payload.get("job")))
        if live is not None:
            live.user_cancelled = True
            live.cancel.set()

    # -- the slots --------------------------------------------------------------------------------------

    def _slot(self) -> None:
        backoff = 0.2
        while True:
            with self._cond:
                if self._stopping:
                    return
                wakes = self._wakes
            try:
                record = self.store.claim(self.id, self.lease_s, time.time())
                backoff = 0.2
            except StoreUnavailable as exc:
                log.warning("cannot claim jobs: %s; retrying in %.1f s", exc, backoff)
                record = None
                time.sleep(backoff)
                backoff = min(5.0, backoff * 2)
                continue
            if record is None:
                with self._cond:
                    if not self._stopping and self._wakes == wakes:
                        self._cond.wait(self.poll_interval_s)
                continue
            with self._cond:
                live = self._live[record.id] = _Live(record.attempts, time.monotonic() + self.lease_s)
                # claimed while stopping: give it straight back (stop() sets _stopping on another thread
                # during the claim; mypy keeps it narrowed to False from the loop's first check)
                if self._stopping:
                    live.cancel.set()  # type: ignore[unreachable]
            try:
                self._run(record, live)
            except Exception:  # never lose a job or a slot to a bug here
                log.exception("job %s: unexpected error in the job slot", record.id)
                self._finish(
                    record.id, live, "failed", reason="internal error in the job coordinator; see its log"
                )
            finally:
                with self._cond:
                    self._live.pop(record.id, None)

    def _run(self, record: JobRecord, live: _Live) -> None:
        job_id = record.id
        fence = _Fence(coordinator=self.id, attempt=live.attempt)
        self.store.notifier.event(
            job_id,
            "state",
            {
                "state": "running",
                "started_at": record.started_at,
                "attempts": record.attempts,
                "coordinator": self.id,
            },
        )
        try:
            spec = JobSpec.model_validate(record.spec)
        except ValidationError as exc:
            self._finish(job_id, live, "failed", reason=f"the stored job is no longer valid: {exc}")
            return
        with live.lock:
            live.sampler = ProgressSampler(
                spec.budget_s, min_interval_s=self.progress_interval_s, max_samples=self.max_progress_samples
            )
        recording = None
        if self.recordings_dir is not None:
            name = recording_name(job_id, live.attempt)
            self.store.set_recording(job_id, name, **fence)
            recording = self.recordings_dir / name
        outcome = self._call_runner(job_id, spec, live, recording)

        with live.lock:
            progress = dict(live.progress)
        if live.lost:
            log.warning(
                "job %s: its lease was lost during attempt %d; this run's outcome (%s) is dropped",
                job_id,
                live.attempt,
                outcome.status,
            )
            return
        if live.cancel.is_set() and not live.user_cancelled and outcome.status != "succeeded":
            # stopped by a shutdown, not by a user
            self._guard(lambda: self.store.save_progress(job_id, progress, **fence))
            if self.store.shared and self._guard(lambda: self.store.release(job_id, self.id, live.attempt)):
                log.info("job %s: stopped by shutdown; given back to the queue", job_id)
                self.store.notifier.event(job_id, "state", {"state": "queued", "released": True})
            else:
                log.info("job %s: stopped by shutdown; it resumes per --on-restart", job_id)
            return
        state = outcome.status
        reason = outcome.reason
        if live.user_cancelled and state != "succeeded":
            state, reason = "cancelled", reason or CANCELLED_REASON
        elif state == "failed" and not reason:
            reason = "the planner failed without giving a reason; see the coordinator's log"
        if progress:  # the run's last report closes its curve (and, like every sample, is an event)
            seq = self._guard(lambda: self.store.append_progress(job_id, live.attempt, sample_of(progress)))
            self.store.notifier.event(job_id, "progress", json.loads(to_json(progress)), event_id=seq)
        self._finish(
            job_id,
            live,
            state,
            reason=reason,
            plan=outcome.plan,
            stats=outcome.stats,
            summary=plan_summary(outcome),
            progress=progress,
        )

    def _finish(self, job_id: str, live: _Live, state: JobState, **fields: Any) -> None:
        def write() -> bool:
            return self.store.finish(
                job_id,
                state,
                time.time(),
                coordinator=self.id,
                attempt=live.attempt,
                **fields,
            )

        done = self._guard(write, retries=8)
        if done:
            self.store.notifier.event(job_id, "end", {"state": state})
        elif done is False:
            log.warning(
                "job %s: not recorded as %s: it is no longer this coordinator's run (lease lost)",
                job_id,
                state,
            )

    def _guard(self, write: Any, retries: int = 3) -> Any:
        """A write that survives a short database outage; None if it never got through."""
        delay = 0.2
        for attempt in range(retries):
            try:
                return write()
            except StoreUnavailable as exc:
                if attempt == retries - 1:
                    log.error("giving up a store write after %d tries: %s", retries, exc)
                    return None
                time.sleep(delay)
                delay = min(5.0, delay * 2)
        return None

    def _call_runner(self, job_id: str, spec: JobSpec, live: _Live, recording: Path | None) -> JobOutcome:
        def progress(update: dict[str, Any]) -> None:
            try:
                self._on_progress(job_id, live, update)
            except Exception:  # a progress report must never break the run
                log.exception("job %s: bad progress report %r", job_id, update)

        try:  # typed as object: a runner from --runner-factory may break its contract
            result: object = self.runner.run(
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
        self.store.notifier.event(job_id, "progress", json.loads(to_json(snapshot)))

    def _flusher(self) -> None:
        """Sends the newest progress every event_interval_s and saves it every persist_interval_s, so a
        runner that reports 1000 times a second costs neither 1000 events nor 1000 writes."""
        tick = max(0.02, min(self.event_interval_s, self.persist_interval_s))
        last_save = time.monotonic()
        while not self._stop_helpers.wait(tick):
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
                    sample = False
                    if live.unsampled and live.sampler is not None and live.sampler.due(now):
                        sample, live.unsampled = True, False
                        live.sampler.take(now)
                    if not (send or store or sample):
                        continue
                    snapshot = dict(live.progress)
                if live.lost:
                    continue
                try:
                    # a stored sample's seq is the id of the event that carries it (SSE Last-Event-ID)
                    event_id = (
                        self.store.append_progress(job_id, live.attempt, sample_of(snapshot))
                        if sample
                        else None
                    )
                    if send or sample:
                        self.store.notifier.event(
                            job_id, "progress", json.loads(to_json(snapshot)), event_id=event_id
                        )
                    if store:
                        self.store.save_progress(
                            job_id,
                            snapshot,
                            coordinator=self.id,
                            attempt=live.attempt,
                        )
                except Exception:  # keep flushing the other jobs
                    log.exception("job %s: saving progress failed", job_id)

    # -- leases, heartbeat, sweep -----------------------------------------------------------------------

    def _keeper(self) -> None:
        tick = max(0.05, self.lease_s / 3)
        while not self._stop_helpers.wait(tick):
            self._renew_all()
            self._heartbeat()
            self._sweep()

    def _renew_all(self) -> None:
        with self._cond:
            lives = list(self._live.items())
        for job_id, live in lives:
            if live.lost:
                continue
            try:
                status = self.store.renew(job_id, self.id, live.attempt, self.lease_s)
            except StoreUnavailable as exc:
                if time.monotonic() >= live.lease_deadline:
                    log.error(
                        "job %s: the store was unreachable for the whole lease (%s); stopping it: "
                        "another coordinator may run it now",
                        job_id,
                        exc,
                    )
                    live.lost = True
                    live.cancel.set()
                else:
                    log.warning("job %s: renewing its lease failed (%s); retrying", job_id, exc)
                continue
            if status == "lost":
                if live.cancel.is_set() and self._stopping:
                    continue
                log.warning(
                    "job %s: its lease is no longer ours (it expired and was re-queued, or the job "
                    "ended); stopping this run",
                    job_id,
                )
                live.lost = True
                live.cancel.set()
                continue
            live.lease_deadline = time.monotonic() + self.lease_s
            if status == "cancel" and not live.user_cancelled:
                live.user_cancelled = True
                live.cancel.set()

    def _heartbeat(self) -> None:
        try:
            self.store.heartbeat(self.info())
        except StoreUnavailable as exc:
            log.warning("heartbeat failed: %s", exc)

    def _sweep(self) -> None:
        try:
            for job in self.store.expire_leases(time.time(), self.max_attempts):
                log.warning(
                    "job %s: the lease of coordinator %s expired after attempt %d: %s",
                    job.id,
                    job.coordinator,
                    job.attempts,
                    {"queued": "re-queued", "failed": "failed", "cancelled": "cancelled (as asked)"}[
                        job.state
                    ],
                )
        except StoreUnavailable as exc:
            log.warning("sweeping expired leases failed: %s", exc)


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


def queue_from_settings(store: JobStore, runner: JobRunner, settings: Settings) -> JobQueue:
    """The coordinator's queue as the service's settings describe it (etamp serve, etamp coordinator)."""
    return JobQueue(
        store,
        runner,
        coordinator_id=settings.coordinator_id,
        max_running=settings.max_running,
        recordings_dir=settings.recordings_path if settings.record else None,
        persist_interval_s=settings.persist_interval_s,
        event_interval_s=settings.event_interval_s,
        lease_s=settings.lease_s,
        max_attempts=settings.max_attempts,
        poll_interval_s=settings.poll_interval_s,
        progress_interval_s=settings.progress_interval_s,
        max_progress_samples=settings.max_progress_samples,
    )
