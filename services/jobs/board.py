"""The API's side of the jobs: submit, cancel, and the events of running jobs, whoever runs them.

It holds nothing a request needs but what the store holds, so any number of API processes can serve the
same jobs: a submission is a row (and a ``jobs`` signal that wakes the coordinators), a cancel is the
store's conditional update or its durable request flag (and a ``cancel`` signal to the coordinator that
runs the job), and the ``events`` signal of every job is handed to this process's SSE streams (an
``EventSink``: the API's api.events.EventHub). The newest progress of each running job is kept from those
events for job views; on a shared store the board also sweeps expired leases, so a job whose coordinators
all died is re-queued (or failed after its attempts) even while no coordinator runs.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
import uuid
from typing import Any, Literal, Protocol

from services.coordinator.spec import JobSpec
from services.jobs.job_queue import JobQueue
from services.jobs.store import CANCELLED_REASON, JobRecord, JobStore, StoreUnavailable

log = logging.getLogger(__name__)

MAX_TRACKED = 10_000  # running jobs whose newest progress is kept

JobEventKind = Literal["progress", "state", "end"]


class EventSink(Protocol):
    """Where the board hands every job event: the API's event hub, which passes it on to its server-sent-event
    streams. Thread-safe, never raises."""

    def publish(
        self, job_id: str, kind: JobEventKind, data: dict[str, Any], *, event_id: int | None = None
    ) -> None: ...


class JobNotFound(LookupError):
    pass


class JobFinished(RuntimeError):
    """The job already ended; the message says how."""


class JobBoard:
    def __init__(
        self,
        store: JobStore,
        hub: EventSink,
        *,
        queue: JobQueue | None = None,
        max_attempts: int = 3,
        sweep_interval_s: float = 2.0,
    ) -> None:
        self.store = store
        self.hub = hub
        self.queue = queue  # the coordinator in this process, if any
        self.max_attempts = max_attempts
        self.sweep_interval_s = sweep_interval_s
        self._progress: collections.OrderedDict[str, dict[str, Any]] = collections.OrderedDict()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._sweeper: threading.Thread | None = None
        self._unsubscribe: list[Any] = []

    def start(self) -> None:
        self._unsubscribe = [self.store.notifier.subscribe("events", self._on_event)]
        if self.store.shared:
            self._sweeper = threading.Thread(target=self._sweep, name="etamp-lease-sweep", daemon=True)
            self._sweeper.start()

    def stop(self) -> None:
        self._stop.set()
        for unsubscribe in self._unsubscribe:
            unsubscribe()
        if self._sweeper is not None:
            self._sweeper.join(3.0)

    # -- requests ---------------------------------------------------------------------------------------

    def submit(self, spec: JobSpec) -> JobRecord:
        return self.store.create(uuid.uuid4().hex[:16], spec.model_dump(mode="json"), time.time())

    def cancel(self, job_id: str) -> JobRecord:
        """Cancel a queued job (it never starts) or ask a running one to stop;
        raises JobNotFound/JobFinished."""
        result = self.store.cancel(job_id, time.time(), CANCELLED_REASON)
        if result.outcome == "missing":
            raise JobNotFound(job_id)
        assert result.record is not None
        if result.outcome == "finished":
            raise JobFinished(
                f"job {job_id} already {result.record.state}; only queued or running jobs can be cancelled"
            )
        if result.outcome == "cancelled":
            self.store.notifier.event(job_id, "end", {"state": "cancelled"})
        return result.record

    def live_progress(self, job_id: str) -> dict[str, Any] | None:
        """The newest progress of a running job: from the coordinator in this process,
        else from the events."""
        if self.queue is not None:
            local = self.queue.live_progress(job_id)
            if local is not None:
                return local
        with self._lock:
            progress = self._progress.get(job_id)
            return dict(progress) if progress is not None else None

    # -- events -----------------------------------------------------------------------------------------

    def _on_event(self, payload: dict[str, Any]) -> None:
        job_id, kind = payload.get("job"), payload.get("kind")
        if not isinstance(job_id, str) or kind not in ("progress", "state", "end"):
            return
        data = payload.get("data")
        data = data if isinstance(data, dict) else {}
        with self._lock:
            if kind == "progress" and data:
                self._progress[job_id] = data
                self._progress.move_to_end(job_id)
                while len(self._progress) > MAX_TRACKED:
                    self._progress.popitem(last=False)
            elif kind == "end" or (kind == "state" and data.get("state") == "queued"):
                self._progress.pop(job_id, None)
        if kind == "progress" and not data:
            return  # too big to travel (services.jobs.notify); views read the stored progress
        event_id = payload.get("id")
        if isinstance(event_id, int):  # a stored progress sample's seq (a hub that gives SSE ids takes it)
            self.hub.publish(job_id, kind, data, event_id=event_id)
        else:
            self.hub.publish(job_id, kind, data)

    def _sweep(self) -> None:
        while not self._stop.wait(self.sweep_interval_s):
            try:
                self.store.expire_leases(time.time(), self.max_attempts)
            except StoreUnavailable as exc:
                log.warning("sweeping expired leases failed: %s", exc)
            except Exception:
                log.exception("sweeping expired leases failed")
