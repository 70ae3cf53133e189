"""A coordinator's job slots: ``max_running`` threads that claim queued jobs from the store and run them.

The same slots run inside ``etamp serve`` (the embedded coordinator) and in every ``etamp coordinator``
process. The store is the truth: a slot takes a job only by the store's claim (oldest first; two claims
never get the same job), holds a lease on it that is renewed every ``lease_s / 3`` seconds, and writes
progress and the outcome fenced by its coordinator id and attempt, so a coordinator that lost the lease
(cut off from the database long enough for another to take the job over) cannot overwrite the new run.

The rules (when to claim, renew, sweep, stop a run, and what a run's end becomes) are
:class:`services.jobs.lifecycle.Lifecycle`, a state machine without I/O; this module is its thin adapter:
one thread per slot carries out the slot's actions (claim, run, finish, release), a keeper thread the timed
ones (renewals, heartbeat, sweep), and each result goes back in as an event. A store that cannot write (its
disk full, the database down) never costs a slot: the write is retried with a backoff and the queue goes
on by itself once it gets through (``store.writes`` says meanwhile what is wrong, for /health).

Progress goes to the store's ``events`` signal (throttled to ``event_interval_s``; every API process
passes it to its SSE streams) and to the store itself (every ``persist_interval_s``, best effort); the
last one is saved with the outcome.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import socket
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict

from pydantic import TypeAdapter, ValidationError

from services.coordinator.spec import JobOutcome, JobSpec
from services.jobs import lifecycle as lc
from services.jobs.history import MAX_SAMPLES, MIN_INTERVAL_S, ProgressSampler, sample_of
from services.jobs.runner_protocol import JobRunner
from services.jobs.settings import JobSettings
from services.jobs.store import (
    CANCELLED_REASON,
    CoordinatorInfo,
    Ending,
    JobStore,
    StoreUnavailable,
    to_json,
)

log = logging.getLogger(__name__)

__all__ = ["CANCELLED_REASON", "JobQueue", "plan_summary", "queue_from_settings", "recording_name"]

DEFAULT_LEASE_S = 10.0
DEFAULT_MAX_ATTEMPTS = 3
MAX_KEEPER_SLEEP_S = 1.0  # the keeper looks at the timers at least this often


def new_coordinator_id() -> str:
    return f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:4]}"


def recording_name(job_id: str, attempt: int) -> str:
    """The first run writes ``<job>.rrd``; a re-run writes its own file, so a lost coordinator still
    writing the old one never mixes two runs in one file."""
    return f"{job_id}.rrd" if attempt <= 1 else f"{job_id}.{attempt}.rrd"


def monotonic_ms() -> int:
    return int(time.monotonic() * 1000)


@dataclass
class _Live:
    """A running job's in-memory side: its cancel event, its newest progress and, once it ended, its
    outcome waiting to be written."""

    attempt: int
    spec: dict[str, Any]  # as claimed
    started_at: float | None = None
    cancel: threading.Event = field(default_factory=threading.Event)
    lost: bool = False  # the lease is gone: another coordinator may run the job now; write nothing
    progress: dict[str, Any] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)
    last_phase: Any = None
    unsent: bool = False  # progress newer than the last event
    unsaved: bool = False  # progress newer than the store's
    unsampled: bool = False  # progress newer than the last stored sample (services.jobs.history)
    sampler: ProgressSampler | None = None
    recording: str | None = None  # its recording's name, when setting it at the start did not get through
    outcome: JobOutcome | None = None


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
        rules = lc.Rules(
            max_running=max_running,
            lease_ms=max(1, int(lease_s * 1000)),
            poll_ms=max(1, int(poll_interval_s * 1000)),
            exclusive=not store.shared,
        )
        self._machine = lc.Lifecycle(rules, monotonic_ms)
        self._lock = threading.Lock()  # around the machine
        self._live: dict[str, _Live] = {}
        self._inboxes: list[queue.SimpleQueue[lc.Action]] = [queue.SimpleQueue() for _ in range(max_running)]
        self._keeper_inbox: queue.SimpleQueue[lc.Action | None] = queue.SimpleQueue()
        self._threads = [
            threading.Thread(target=self._slot, args=(i,), name=f"etamp-job-slot-{i}", daemon=True)
            for i in range(max_running)
        ]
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
            notifier.subscribe("jobs", lambda _payload: self._feed(lc.Wake())),
            notifier.subscribe("cancel", self._on_cancel_signal),
            notifier.subscribe("reconnected", lambda _payload: self._feed(lc.Wake())),
        ]
        for t in (*self._threads, *self._helpers):
            t.start()
        self._feed(lc.Start())

    def stop(self, timeout: float = 10.0) -> None:
        """Stop taking jobs and ask running ones to stop (services.jobs.lifecycle says what becomes of
        them)."""
        self._feed(lc.Stop())
        deadline = time.monotonic() + timeout
        for t in self._threads:
            t.join(max(0.0, deadline - time.monotonic()))
        self._stop_helpers.set()
        self._keeper_inbox.put(None)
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
        with self._lock:
            return self._machine.running()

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

    # -- the machine ------------------------------------------------------------------------------------

    def _feed(self, event: lc.Event) -> None:
        """One event into the machine; its actions to the threads that carry them out."""
        with self._lock:
            actions = self._machine.handle(event)
        for action in actions:
            if isinstance(action, lc.StopRun):
                live = self._live.get(action.job_id)
                if live is not None:
                    live.lost = live.lost or action.why == "lost"
                    live.cancel.set()
                if action.why == "lost":
                    log.warning(
                        "job %s: its lease is no longer ours (it lapsed and may be re-queued, or the job "
                        "ended); stopping this run",
                        action.job_id,
                    )
            elif isinstance(action, lc.Leave):
                self._leave(action)
            elif isinstance(action, lc.SLOT_ACTIONS):
                self._inboxes[action.slot].put(action)
            else:
                self._keeper_inbox.put(action)

    def _on_cancel_signal(self, payload: dict[str, Any]) -> None:
        self._feed(lc.CancelAsked(str(payload.get("job"))))

    # -- the slots --------------------------------------------------------------------------------------

    def _slot(self, index: int) -> None:
        inbox = self._inboxes[index]
        while True:
            action = inbox.get()
            if isinstance(action, lc.Exit):
                return
            self._feed(self._carry_out(action))

    def _carry_out(self, action: lc.Action) -> lc.Event:
        """A slot's action against the store or the runner, and what came of it (never an exception: a bug
        or a store error here must cost neither the job nor the slot)."""
        match action:
            case lc.Claim(slot):
                try:
                    record = self.store.claim(self.id, self.lease_s, time.time())
                except Exception as exc:
                    _log_store_error("claiming a job", exc)
                    return lc.StoreFailed("claim", str(exc), slot=slot)
                if record is None:
                    return lc.NothingQueued(slot)
                with self._lock:
                    self._live[record.id] = _Live(record.attempts, record.spec, record.started_at)
                return lc.Claimed(slot, record.id, record.attempts)
            case lc.Run(slot, job_id, _attempt):
                try:
                    status, reason = self._run(job_id, self._live[job_id])
                except Exception:
                    log.exception("job %s: unexpected error in the job slot", job_id)
                    self._live[job_id].outcome = JobOutcome(status="failed")
                    status, reason = "failed", "internal error in the job coordinator; see its log"
                return lc.RunEnded(slot, job_id, status, reason)
            case lc.Finish() | lc.Release():
                try:
                    landed = self._write(action)
                except Exception as exc:
                    _log_store_error(f"recording the end of job {action.job_id}", exc)
                    return lc.StoreFailed(
                        "finish" if isinstance(action, lc.Finish) else "release",
                        str(exc),
                        slot=action.slot,
                        job_id=action.job_id,
                    )
                with self._lock:
                    self._live.pop(action.job_id, None)
                return lc.Written(action.slot, action.job_id, landed)
        raise AssertionError(f"not a slot action: {action!r}")

    def _run(self, job_id: str, live: _Live) -> tuple[lc.Finished, str | None]:
        """Run the job; its outcome waits in ``live`` for the machine's write."""
        fence = _Fence(coordinator=self.id, attempt=live.attempt)
        self.store.notifier.event(
            job_id,
            "state",
            {
                "state": "running",
                "started_at": live.started_at,
                "attempts": live.attempt,
                "coordinator": self.id,
            },
        )
        try:
            spec = JobSpec.model_validate(live.spec)
        except ValidationError as exc:
            live.outcome = JobOutcome(status="failed", reason=f"the stored job is no longer valid: {exc}")
            return "failed", live.outcome.reason
        with live.lock:
            live.sampler = ProgressSampler(
                spec.budget_s, min_interval_s=self.progress_interval_s, max_samples=self.max_progress_samples
            )
        recording = None
        if self.recordings_dir is not None:
            name = recording_name(job_id, live.attempt)
            if not _best_effort(
                f"naming job {job_id}'s recording", lambda: self.store.set_recording(job_id, name, **fence)
            ):
                live.recording = name  # written with the outcome instead
            recording = self.recordings_dir / name
        outcome = self._call_runner(job_id, spec, live, recording)
        with live.lock:
            progress = dict(live.progress)
        if (
            progress and not live.lost
        ):  # the run's last report closes its curve (and, like every sample, is an event)
            seq = _best_effort(
                f"saving job {job_id}'s last progress sample",
                lambda: self.store.append_progress(job_id, live.attempt, sample_of(progress)),
            )
            self.store.notifier.event(job_id, "progress", json.loads(to_json(progress)), event_id=seq)
        live.outcome = outcome
        return outcome.status, outcome.reason

    def _write(self, action: lc.Finish | lc.Release) -> bool:
        """The machine's write of a run's end; False when the fence refused it (the lease was lost)."""
        job_id = action.job_id
        live = self._live.get(job_id) or _Live(action.attempt, {})
        with live.lock:
            progress = dict(live.progress)
        if isinstance(action, lc.Release):
            _best_effort(
                f"saving job {job_id}'s progress",
                lambda: self.store.save_progress(
                    job_id, progress, coordinator=self.id, attempt=action.attempt
                ),
            )
            released = self.store.release(job_id, self.id, action.attempt)
            if released:
                log.info("job %s: stopped by shutdown; given back to the queue", job_id)
                self.store.notifier.event(job_id, "state", {"state": "queued", "released": True})
            return released
        outcome = live.outcome or JobOutcome(status="failed")
        end = Ending(
            action.state,
            reason=action.reason,
            plan=outcome.plan,
            stats=outcome.stats,
            summary=plan_summary(outcome),
            progress=progress,
            recording=live.recording,
        )
        try:
            done = self._finish(job_id, action.attempt, end)
        except StoreUnavailable as exc:
            if action.fallback is None:
                raise
            log.error("job %s: its outcome could not be stored (%s); recording it as failed", job_id, exc)
            end = Ending("failed", reason=action.fallback, recording=live.recording)
            done = self._finish(job_id, action.attempt, end)
        if done:
            self.store.notifier.event(job_id, "end", {"state": end.state})
        else:
            log.warning(
                "job %s: not recorded as %s: it is no longer this coordinator's run (lease lost)",
                job_id,
                end.state,
            )
        return done

    def _finish(self, job_id: str, attempt: int, end: Ending) -> bool:
        return self.store.finish(job_id, end, time.time(), coordinator=self.id, attempt=attempt)

    def _leave(self, action: lc.Leave) -> None:
        with self._lock:
            live = self._live.pop(action.job_id, None)
        if action.lost:
            status = live.outcome.status if live is not None and live.outcome is not None else "?"
            log.warning(
                "job %s: its lease was lost during this run; its outcome (%s) is dropped",
                action.job_id,
                status,
            )
            return
        if live is not None:
            with live.lock:
                progress = dict(live.progress)
            _best_effort(
                f"saving job {action.job_id}'s progress",
                lambda: self.store.save_progress(
                    action.job_id, progress, coordinator=self.id, attempt=live.attempt
                ),
            )
        log.info("job %s: stopped by shutdown; it resumes per --on-restart", action.job_id)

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
        try:  # a plain dataclass: pydantic checks it as it checks a model (a dict of its fields, typed)
            return TypeAdapter(JobOutcome).validate_python(result)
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
            now = time.monotonic()
            with self._lock:
                lives = list(self._live.items())
            for job_id, live in lives:
                with live.lock:
                    if live.outcome is not None:
                        continue  # ended: the outcome's write carries its last progress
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
                except StoreUnavailable as exc:  # best effort: the store logs the outage once
                    log.debug("job %s: saving progress failed: %s", job_id, exc)
                except Exception:  # keep flushing the other jobs
                    log.exception("job %s: saving progress failed", job_id)

    # -- leases, heartbeat, sweep -----------------------------------------------------------------------

    def _keeper(self) -> None:
        """The timed actions: renewals, heartbeats, sweeps, fed a Tick whenever the machine has one due."""
        while True:
            with self._lock:
                due_ms = self._machine.next_due_ms()
            # at least 10 ms: a timer the machine cannot act on yet never makes this loop spin
            wait_s = min(MAX_KEEPER_SLEEP_S, max(0.01, (due_ms - monotonic_ms()) / 1000))
            try:
                action = self._keeper_inbox.get(timeout=wait_s)
            except queue.Empty:
                self._feed(lc.Tick())
                continue
            if action is None:
                return
            self._feed(self._keep(action))

    def _keep(self, action: lc.Action) -> lc.Event:
        match action:
            case lc.Renew(job_id, attempt):
                try:
                    status = self.store.renew(job_id, self.id, attempt, self.lease_s)
                except Exception as exc:
                    _log_store_error(f"renewing job {job_id}'s lease", exc)
                    return lc.StoreFailed("renew", str(exc), job_id=job_id)
                return lc.Renewed(job_id, status)
            case lc.Heartbeat():
                try:
                    self.store.heartbeat(self.info())
                except Exception as exc:
                    _log_store_error("the heartbeat", exc)
                    return lc.StoreFailed("heartbeat", str(exc))
                return lc.StoreDone("heartbeat")
            case lc.Sweep():
                try:
                    self._sweep()
                except Exception as exc:
                    _log_store_error("sweeping expired leases", exc)
                    return lc.StoreFailed("sweep", str(exc))
                return lc.StoreDone("sweep")
        raise AssertionError(f"not a keeper action: {action!r}")

    def _sweep(self) -> None:
        for job in self.store.expire_leases(time.time(), self.max_attempts):
            log.warning(
                "job %s: the lease of coordinator %s expired after attempt %d: %s",
                job.id,
                job.coordinator,
                job.attempts,
                {"queued": "re-queued", "failed": "failed", "cancelled": "cancelled (as asked)"}[job.state],
            )


def _log_store_error(what: str, exc: Exception) -> None:
    """A store error is expected in an outage (the store logs the outage once); anything else is a bug."""
    if isinstance(exc, StoreUnavailable):
        log.debug("%s failed: %s", what, exc)
    else:
        log.error("%s failed", what, exc_info=exc)


def _best_effort(what: str, write: Any) -> Any:
    """A store call whose failure the run survives; None if it did not get through."""
    try:
        return write()
    except Exception as exc:
        _log_store_error(what, exc)
        return None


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


def queue_from_settings(store: JobStore, runner: JobRunner, settings: JobSettings) -> JobQueue:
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
