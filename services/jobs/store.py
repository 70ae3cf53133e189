"""The job store: one interface, two implementations.

- ``SqliteJobStore`` (services.jobs.store_sqlite): one SQLite file in WAL mode, owned by one ``etamp serve``
  (the embedded default: nothing to install).
- ``PostgresJobStore`` (services.jobs.store_postgres): a PostgreSQL database shared by any number of API
  replicas and ``etamp coordinator`` processes on any hosts; jobs are claimed with ``SELECT ... FOR UPDATE
  SKIP LOCKED`` and cancels, progress and new jobs travel between processes by LISTEN/NOTIFY.

State changes are conditional updates (``... WHERE state = 'queued'``): whoever changes a job's state first
wins, which makes "cancel a queued job" and "claim the next job" safe against each other without a lock
spanning the processes. A running job belongs to one coordinator, which holds a *lease* on it and renews
it; every write a coordinator makes about a job is fenced by its id and the attempt number it claimed, so
a coordinator that lost its lease (it was cut off, another took the job over) can no longer change it. A job
whose lease expired is re-queued (keeping its attempt count) or, after ``max_attempts`` starts, failed with
the reason. Lease times use the store's own clock, so the coordinators' clocks need not agree.
"""

from __future__ import annotations

import builtins
import json
import logging
import math
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal
from urllib.parse import urlsplit, urlunsplit

from services.jobs.history import ProgressSample

if TYPE_CHECKING:
    from services.jobs.notify import Notifier

log = logging.getLogger(__name__)

# the name of a job's state (services.bus.dispatcher.JobState is another thing: the pool's record of a job)
JobStateName = Literal["queued", "running", "succeeded", "failed", "cancelled"]
STATES: tuple[JobStateName, ...] = ("queued", "running", "succeeded", "failed", "cancelled")
FINISHED: frozenset[str] = frozenset({"succeeded", "failed", "cancelled"})

INTERRUPTED_REASON = (
    "interrupted: the service stopped while this job was running; submit it again "
    "(or start the service with --on-restart requeue to re-run such jobs automatically)"
)
CANCELLED_REASON = "cancelled by request"


def lost_reason(attempts: int) -> str:
    return (
        f"its coordinator stopped renewing its lease on each of its {attempts} attempt(s) (killed, "
        "crashed or cut off from the database), so it was not re-queued again; "
        "see the coordinators' logs (a job that crashes its coordinator does so every time) "
        "and submit it again to retry"
    )


class StoreLocked(RuntimeError):
    """Another service already uses this data directory (SQLite)."""


class StoreUnavailable(RuntimeError):
    """The database cannot be reached or refused the request; the message says which and what to check."""


class StoreFull(StoreUnavailable):
    """The database cannot write: its disk is full (SQLite's "database or disk is full", PostgreSQL's
    SQLSTATE 53100). Reads still work; writes get through again once space is freed."""


class WriteHealth:
    """Whether a store's writes get through: failing from the first failed write until a write that
    changes a row lands again (a statement that matched nothing proves nothing). Logged once each way."""

    def __init__(self, where: str) -> None:
        self.where = where
        self._lock = threading.Lock()
        self._since: float | None = None  # time.monotonic() of the first failure of this outage
        self._message = ""

    def failed(self, message: str) -> None:
        with self._lock:
            first = self._since is None
            if first:
                self._since = time.monotonic()
            self._message = message
        if first:
            log.error("the job store cannot write: %s", message)

    def wrote(self) -> None:
        with self._lock:
            since, self._since = self._since, None
        if since is not None:
            log.warning("the job store %s writes again after %.1f s", self.where, time.monotonic() - since)

    def problem(self) -> str | None:
        """What is wrong, for /health; None while writes get through."""
        with self._lock:
            if self._since is None:
                return None
            return f"the job store cannot write (for {time.monotonic() - self._since:.0f} s): {self._message}"


@dataclass(frozen=True)
class JobRecord:
    """A job as stored; the API turns it into a response (api.schemas.JobView), never returns it as is."""

    seq: int
    id: str
    state: JobStateName
    spec: dict[str, Any]
    progress: dict[str, Any]
    reason: str | None
    has_plan: bool
    stats: dict[str, Any]
    summary: dict[str, Any]  # cost and number of actions of the plan, for listings without the plan
    attempts: int
    created_at: float
    started_at: float | None
    finished_at: float | None
    coordinator: str | None = None  # the coordinator that runs (or last ran) it
    lease_expires_at: float | None = None  # store clock; None unless running under a lease
    cancel_requested: bool = False
    recording: str | None = None  # its recording's file name, relative to the recordings directory

    @property
    def finished(self) -> bool:
        return self.state in FINISHED


@dataclass(frozen=True)
class Ending:
    """How a job ended, as ``JobStore.finish`` records it."""

    state: JobStateName  # one of FINISHED
    reason: str | None = None
    plan: dict[str, Any] | None = None
    stats: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)  # the plan's cost and length (listings)
    progress: dict[str, Any] | None = None  # the run's last progress; None keeps the stored one
    recording: str | None = None  # its recording's file name, when the run could not record it at its start


@dataclass
class Page:
    items: list[JobRecord]
    total: int
    next_cursor: int | None = None


LeaseStatus = Literal["held", "cancel", "lost"]


@dataclass(frozen=True)
class CancelResult:
    """What a cancel did: ``cancelled`` (it was queued: it never starts), ``requested`` (it is running: its
    coordinator stops it), ``finished`` (too late: it had ended), ``missing`` (no such job)."""

    outcome: Literal["cancelled", "requested", "finished", "missing"]
    record: JobRecord | None


@dataclass(frozen=True)
class Expired:
    """A running job whose lease ran out, and what the sweep made of it."""

    id: str
    state: Literal["queued", "failed", "cancelled"]
    attempts: int
    coordinator: str | None


@dataclass
class CoordinatorInfo:
    """A coordinator's heartbeat: who it is, what it runs, the workers it sees."""

    id: str
    host: str
    pid: int
    started_at: float
    max_running: int
    running: list[str] = field(default_factory=list)
    workers: list[dict[str, Any]] = field(default_factory=list)
    seen_at: float = 0.0  # store clock, set by the store
    age_s: float = 0.0  # seconds since its last heartbeat (store clock), set by the store


def to_json(value: Any) -> str:
    """JSON that a browser can parse: non-finite floats become null, unknown objects their str()."""
    return json.dumps(_finite(value), default=_fallback, separators=(",", ":"))


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def _fallback(value: Any) -> Any:
    item = getattr(value, "item", None)  # numpy scalars
    if callable(item):
        try:
            return _finite(item())
        except (TypeError, ValueError):
            pass
    tolist = getattr(value, "tolist", None)  # numpy arrays
    if callable(tolist):
        return _finite(tolist())
    if hasattr(value, "model_dump"):
        return _finite(value.model_dump(mode="json"))
    return str(value)


class JobStore(ABC):
    """Where jobs live. Thread-safe; every method is one short transaction."""

    dialect: Literal["sqlite", "postgresql"]
    shared: bool  # whether other processes (coordinators, API replicas) may use it at the same time
    where: str  # for messages: the file, or the database URL without its password

    @property
    @abstractmethod
    def notifier(self) -> Notifier:
        """Cross-process signals: new jobs, cancels, job events (services.jobs.notify)."""

    @abstractmethod
    def close(self) -> None: ...

    # -- reads ------------------------------------------------------------------------------------------

    @abstractmethod
    def get(self, job_id: str) -> JobRecord | None: ...

    @abstractmethod
    def get_plan(self, job_id: str) -> dict[str, Any] | None: ...

    @abstractmethod
    def list(
        self, *, states: Sequence[str] = (), limit: int = 50, offset: int = 0, before: int | None = None
    ) -> Page:
        """Newest first. ``before`` (a cursor: the seq of the last item seen) takes precedence over offset."""

    @abstractmethod
    def ids_in_state(self, state: JobStateName) -> builtins.list[str]:
        """Job ids in one state, oldest first (the queue's order)."""

    @abstractmethod
    def counts(self) -> dict[str, int]: ...

    # -- the API's writes -------------------------------------------------------------------------------

    @abstractmethod
    def create(self, job_id: str, spec: dict[str, Any], now: float) -> JobRecord:
        """A new queued job (it goes to the end of the queue)."""

    @abstractmethod
    def cancel(self, job_id: str, now: float, reason: str = CANCELLED_REASON) -> CancelResult:
        """Cancel a queued job at once, or ask a running one's coordinator to stop it."""

    # -- the coordinators' writes -----------------------------------------------------------------------

    @abstractmethod
    def claim(self, coordinator: str, lease_s: float, now: float) -> JobRecord | None:
        """Take the oldest queued job: it becomes running, one more attempt, leased to ``coordinator`` for
        ``lease_s`` seconds. None when nothing is queued. Two claims never get the same job."""

    @abstractmethod
    def mark_running(self, job_id: str, now: float) -> bool:
        """queued -> running for one job, without a lease; False if it is no longer queued."""

    @abstractmethod
    def renew(self, job_id: str, coordinator: str, attempt: int, lease_s: float) -> LeaseStatus:
        """Extend the lease: ``held``; ``cancel`` when a cancel was requested (the lease is extended too);
        ``lost`` when the job is no longer this coordinator's run (expired and taken over, or ended)."""

    @abstractmethod
    def set_recording(
        self, job_id: str, name: str, *, coordinator: str | None = None, attempt: int | None = None
    ) -> bool:
        """Record the file name (relative to the recordings directory) of the job's recording."""

    @abstractmethod
    def save_progress(
        self,
        job_id: str,
        progress: dict[str, Any],
        *,
        coordinator: str | None = None,
        attempt: int | None = None,
    ) -> bool: ...

    @abstractmethod
    def finish(
        self,
        job_id: str,
        end: Ending,
        now: float,
        *,
        from_states: Iterable[str] = ("running",),
        coordinator: str | None = None,
        attempt: int | None = None,
    ) -> bool:
        """Move a job to the finished state ``end`` says, once; False if it was not in one of
        ``from_states`` (or, with ``coordinator`` and ``attempt``, no longer that coordinator's run)."""

    @abstractmethod
    def release(self, job_id: str, coordinator: str, attempt: int) -> bool:
        """running -> queued, keeping its place: a coordinator that stops gives its unfinished job back."""

    @abstractmethod
    def expire_leases(self, now: float, max_attempts: int) -> builtins.list[Expired]:
        """Sweep running jobs whose lease ran out: cancelled if a cancel was asked, failed after
        ``max_attempts`` starts, else queued again (in their place)."""

    @abstractmethod
    def recover(
        self, policy: Literal["requeue", "interrupt"], now: float, max_attempts: int | None = None
    ) -> builtins.list[str]:
        """At start-up of the one service that owns the store (SQLite): jobs left 'running' by a stopped
        service are re-queued (failed once they reached ``max_attempts``) or marked interrupted. Returns
        the ids it changed."""

    # -- progress history (services.jobs.history) ------------------------------------------------------------

    @abstractmethod
    def append_progress(self, job_id: str, attempt: int, sample: dict[str, Any]) -> int:
        """Store one progress sample of run ``attempt`` of a job; returns its seq (increasing store-wide)."""

    @abstractmethod
    def progress_history(
        self, job_id: str, attempt: int, *, after: int = 0, limit: int | None = None
    ) -> builtins.list[ProgressSample]:
        """Samples of run ``attempt`` of a job with seq > ``after``, oldest first."""

    # -- coordinators -----------------------------------------------------------------------------------

    @abstractmethod
    def heartbeat(self, info: CoordinatorInfo) -> None: ...

    @abstractmethod
    def coordinators(self, max_age_s: float) -> builtins.list[CoordinatorInfo]:
        """Coordinators heard from within ``max_age_s`` seconds, oldest first."""

    @abstractmethod
    def remove_coordinator(self, coordinator: str) -> None: ...

    @abstractmethod
    def clock(self) -> float:
        """The store's clock (seconds since the epoch) that leases are measured with."""

    @property
    @abstractmethod
    def writes(self) -> WriteHealth:
        """Whether this store's writes get through (/health says degraded while they do not)."""


# -- URLs -------------------------------------------------------------------------------------------------

DB_URL_FORMS = "postgresql://USER@HOST[:PORT]/DBNAME, sqlite:///ABSOLUTE/PATH or sqlite:RELATIVE/PATH"


@dataclass(frozen=True)
class DbUrl:
    dialect: Literal["sqlite", "postgresql"]
    url: str  # as given (PostgreSQL: passed to libpq)
    path: Path | None = None  # SQLite

    @property
    def shown(self) -> str:
        return redact(self.url)


def parse_db_url(url: str) -> DbUrl:
    """``postgresql://...`` (or ``postgres://``), ``sqlite:///abs/path``, ``sqlite:rel/path``; ValueError
    naming the accepted forms otherwise."""
    text = url.strip()
    if not text:
        raise ValueError(f"the database URL is empty; give one of {DB_URL_FORMS}")
    scheme = text.split(":", 1)[0].lower() if ":" in text else ""
    if scheme in ("postgresql", "postgres"):
        parts = urlsplit(text)
        if not parts.hostname and "host=" not in (parts.query or ""):
            raise ValueError(f"{redact(text)!r} names no host; give {DB_URL_FORMS.split(',')[0]}")
        if not parts.path.strip("/"):
            raise ValueError(f"{redact(text)!r} names no database; end it with /DBNAME (e.g. /etamp)")
        return DbUrl("postgresql", text)
    if scheme == "sqlite":
        rest = text[len("sqlite:") :]
        if rest.startswith("//"):
            rest = rest[2:]  # sqlite:///abs -> /abs
            if not rest.startswith("/"):
                raise ValueError(
                    f"{text!r}: write sqlite:///ABSOLUTE/PATH (three slashes) or sqlite:RELATIVE/PATH"
                )
        if not rest or rest.endswith("/"):
            raise ValueError(f"{text!r} names no file; give {DB_URL_FORMS.split(', ', 1)[1]}")
        return DbUrl("sqlite", text, Path(rest))
    raise ValueError(f"unknown database URL {redact(text)!r}; give one of {DB_URL_FORMS}")


def redact(url: str) -> str:
    """The URL without its password (for messages and logs)."""
    try:
        parts = urlsplit(url)
    except ValueError:
        return "<unparseable URL>"
    if parts.password is None:
        return url
    netloc = parts.netloc.rsplit("@", 1)
    user = netloc[0].split(":", 1)[0]
    return urlunsplit(parts._replace(netloc=f"{user}:***@{netloc[1]}"))
