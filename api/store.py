"""The job store: one SQLite file in WAL mode, so jobs and results survive a restart of the service.

State changes are conditional updates (``... WHERE state = 'queued'``): whoever changes a job's state first
wins, which makes "cancel a queued job" and "start the next job" safe against each other without a
lock spanning the queue and the database. One connection is shared behind a lock; every statement is
short, and a crash loses nothing committed (WAL keeps committed transactions across a process crash).
"""

from __future__ import annotations

import fcntl
import json
import math
import sqlite3
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from api.history import ProgressSample

JobState = Literal["queued", "running", "succeeded", "failed", "cancelled"]
STATES: tuple[JobState, ...] = ("queued", "running", "succeeded", "failed", "cancelled")
FINISHED: frozenset[str] = frozenset({"succeeded", "failed", "cancelled"})

INTERRUPTED_REASON = (
    "interrupted: the service stopped while this job was running; submit it again "
    "(or start the service with --on-restart requeue to re-run such jobs automatically)"
)

SCHEMA_VERSION = 2  # 2: progress_samples (a job's progress history)
_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    state TEXT NOT NULL CHECK (state IN ('queued','running','succeeded','failed','cancelled')),
    spec TEXT NOT NULL,
    progress TEXT NOT NULL DEFAULT '{}',
    reason TEXT,
    plan TEXT,
    stats TEXT NOT NULL DEFAULT '{}',
    summary TEXT NOT NULL DEFAULT '{}',
    attempts INTEGER NOT NULL DEFAULT 0,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL
);
CREATE INDEX IF NOT EXISTS jobs_state_seq ON jobs (state, seq);
CREATE TABLE IF NOT EXISTS progress_samples (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id TEXT NOT NULL,
    attempt INTEGER NOT NULL,
    elapsed_s REAL,
    data TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS progress_samples_job ON progress_samples (job_id, attempt, seq);
"""
_COLUMNS = "seq, id, state, spec, progress, reason, plan IS NOT NULL, stats, summary, attempts, created_at, started_at, finished_at"


class StoreLocked(RuntimeError):
    """Another service already uses this data directory."""


@dataclass(frozen=True)
class JobRecord:
    """A job as stored; the API turns it into a response (api.schemas.JobView), never returns it as is."""

    seq: int
    id: str
    state: JobState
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

    @property
    def finished(self) -> bool:
        return self.state in FINISHED


@dataclass
class Page:
    items: list[JobRecord]
    total: int
    next_cursor: int | None = None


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


class JobStore:
    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # One service per data directory: a second one would run the same queued jobs twice.
        self._lock_file = open(self.path.with_suffix(".lock"), "w")  # noqa: SIM115 (held until close)
        try:
            fcntl.flock(self._lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock_file.close()
            raise StoreLocked(
                f"{self.path.parent} is in use by another running service; stop it or choose --data-dir"
            ) from None
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=10)
        self._lock = threading.Lock()
        with self._lock:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(_SCHEMA)
            self._db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")

    def close(self) -> None:
        with self._lock:
            self._db.close()
        fcntl.flock(self._lock_file, fcntl.LOCK_UN)
        self._lock_file.close()

    # -- reads ------------------------------------------------------------------------------------------

    def get(self, job_id: str) -> JobRecord | None:
        with self._lock:
            row = self._db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _record(row) if row else None

    def get_plan(self, job_id: str) -> dict[str, Any] | None:
        with self._lock:
            row = self._db.execute("SELECT plan FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return json.loads(row[0]) if row and row[0] is not None else None

    def list(
        self, *, states: Sequence[str] = (), limit: int = 50, offset: int = 0, before: int | None = None
    ) -> Page:
        """Newest first. ``before`` (a cursor: the seq of the last item seen) takes precedence over offset."""
        where, args = [], []
        if states:
            where.append(f"state IN ({','.join('?' * len(states))})")
            args.extend(states)
        clause = f"WHERE {' AND '.join(where)}" if where else ""
        with self._lock:
            total = self._db.execute(f"SELECT COUNT(*) FROM jobs {clause}", args).fetchone()[0]
            page_where = list(where)
            page_args = list(args)
            if before is not None:
                page_where.append("seq < ?")
                page_args.append(before)
                offset = 0
            page_clause = f"WHERE {' AND '.join(page_where)}" if page_where else ""
            rows = self._db.execute(
                f"SELECT {_COLUMNS} FROM jobs {page_clause} ORDER BY seq DESC LIMIT ? OFFSET ?",
                [*page_args, limit + 1, offset],
            ).fetchall()
        items = [_record(r) for r in rows[:limit]]
        next_cursor = items[-1].seq if len(rows) > limit and items else None
        return Page(items=items, total=total, next_cursor=next_cursor)

    def ids_in_state(self, state: JobState) -> list[str]:
        """Job ids in one state, oldest first (the queue's order)."""
        with self._lock:
            rows = self._db.execute("SELECT id FROM jobs WHERE state = ? ORDER BY seq", (state,)).fetchall()
        return [r[0] for r in rows]

    def counts(self) -> dict[str, int]:
        with self._lock:
            rows = self._db.execute("SELECT state, COUNT(*) FROM jobs GROUP BY state").fetchall()
        counts = dict.fromkeys(STATES, 0)
        counts.update({s: n for s, n in rows})
        return counts

    # -- writes -----------------------------------------------------------------------------------------

    def create(self, job_id: str, spec: dict[str, Any], now: float) -> JobRecord:
        with self._lock:
            self._db.execute(
                "INSERT INTO jobs (id, state, spec, created_at) VALUES (?, 'queued', ?, ?)",
                (job_id, to_json(spec), now),
            )
        record = self.get(job_id)
        assert record is not None
        return record

    def mark_running(self, job_id: str, now: float) -> bool:
        """queued -> running; False if the job is no longer queued (cancelled meanwhile)."""
        return self._update(
            "UPDATE jobs SET state='running', started_at=?, finished_at=NULL, attempts=attempts+1 "
            "WHERE id=? AND state='queued'",
            (now, job_id),
        )

    def save_progress(self, job_id: str, progress: dict[str, Any]) -> None:
        self._update("UPDATE jobs SET progress=? WHERE id=? AND state='running'", (to_json(progress), job_id))

    def finish(
        self,
        job_id: str,
        state: JobState,
        now: float,
        *,
        reason: str | None = None,
        plan: dict[str, Any] | None = None,
        stats: dict[str, Any] | None = None,
        summary: dict[str, Any] | None = None,
        progress: dict[str, Any] | None = None,
        from_states: Iterable[str] = ("running",),
    ) -> bool:
        """Move a job to a finished state, once; False if it was not in one of ``from_states``."""
        assert state in FINISHED
        from_states = tuple(from_states)
        sets = ["state=?", "finished_at=?", "reason=?", "plan=?", "stats=?", "summary=?"]
        args: list[Any] = [
            state,
            now,
            reason,
            None if plan is None else to_json(plan),
            to_json(stats or {}),
            to_json(summary or {}),
        ]
        if progress is not None:
            sets.append("progress=?")
            args.append(to_json(progress))
        return self._update(
            f"UPDATE jobs SET {', '.join(sets)} WHERE id=? AND state IN ({','.join('?' * len(from_states))})",
            (*args, job_id, *from_states),
        )

    def recover(self, policy: Literal["requeue", "interrupt"], now: float) -> list[str]:
        """At start-up: jobs left 'running' by a stopped service are re-queued or marked failed.

        Returns the ids it changed. Re-queued jobs keep their place in line (their seq)."""
        running = self.ids_in_state("running")
        for job_id in running:
            if policy == "requeue":
                self._update(
                    "UPDATE jobs SET state='queued', started_at=NULL WHERE id=? AND state='running'",
                    (job_id,),
                )
            else:
                self.finish(job_id, "failed", now, reason=INTERRUPTED_REASON)
        return running

    # -- progress history (api.history) ---------------------------------------------------------------

    def append_progress(self, job_id: str, attempt: int, sample: dict[str, Any]) -> int:
        """Store one progress sample of run ``attempt`` of a job; returns its seq (increasing store-wide)."""
        elapsed = sample.get("elapsed_s")
        elapsed = float(elapsed) if isinstance(elapsed, int | float) and not isinstance(elapsed, bool) else None
        with self._lock:
            cur = self._db.execute(
                "INSERT INTO progress_samples (job_id, attempt, elapsed_s, data) VALUES (?, ?, ?, ?)",
                (job_id, attempt, elapsed, to_json({k: v for k, v in sample.items() if k != "elapsed_s"})),
            )
        return int(cur.lastrowid)

    def progress_history(
        self, job_id: str, attempt: int, *, after: int = 0, limit: int | None = None
    ) -> list[ProgressSample]:
        """Samples of run ``attempt`` of a job with seq > ``after``, oldest first."""
        sql = (
            "SELECT seq, attempt, elapsed_s, data FROM progress_samples "
            "WHERE job_id = ? AND attempt = ? AND seq > ? ORDER BY seq"
        )
        args: list[Any] = [job_id, attempt, after]
        if limit is not None:
            sql += " LIMIT ?"
            args.append(limit)
        with self._lock:
            rows = self._db.execute(sql, args).fetchall()
        return [ProgressSample(seq, att, elapsed, json.loads(data)) for seq, att, elapsed, data in rows]

    def _update(self, sql: str, args: Sequence[Any]) -> bool:
        with self._lock:
            return self._db.execute(sql, args).rowcount > 0


def _record(row: Sequence[Any]) -> JobRecord:
    (
        seq,
        job_id,
        state,
        spec,
        progress,
        reason,
        has_plan,
        stats,
        summary,
        attempts,
        created,
        started,
        finished,
    ) = row
    return JobRecord(
        seq=seq,
        id=job_id,
        state=state,
        spec=json.loads(spec),
        progress=json.loads(progress),
        reason=reason,
        has_plan=bool(has_plan),
        stats=json.loads(stats),
        summary=json.loads(summary),
        attempts=attempts,
        created_at=created,
        started_at=started,
        finished_at=finished,
    )
