"""The job store's statements, written once for both dialects (services.jobs.store_sqlite and
services.jobs.store_postgres).

Statements use ``?`` placeholders (PostgreSQL's driver gets ``%s``) and ``{now}`` for the store's clock
(SQLite: its own ``julianday('now')``; PostgreSQL: the server's ``clock_timestamp()``), so leases are
measured by one clock however many hosts renew them. Only the claim differs: PostgreSQL adds
``FOR UPDATE SKIP LOCKED`` so that concurrent claims take different jobs without waiting on each other.
"""

from __future__ import annotations

import builtins
import functools
import json
from abc import abstractmethod
from collections.abc import Iterable, Sequence
from typing import Any, Literal

from services.jobs.history import ProgressSample
from services.jobs.store import (
    CANCELLED_REASON,
    FINISHED,
    INTERRUPTED_REASON,
    STATES,
    CancelResult,
    CoordinatorInfo,
    Ending,
    Expired,
    JobRecord,
    JobStateName,
    JobStore,
    LeaseStatus,
    Page,
    StoreUnavailable,
    WriteHealth,
    lost_reason,
    to_json,
)

COLUMNS = (
    "seq, id, state, spec, progress, reason, plan IS NOT NULL, stats, summary, attempts, created_at, "
    "started_at, finished_at, coordinator, lease_expires_at, cancel_requested, recording"
)
Rows = Sequence[Sequence[Any]]
_WRITES = frozenset({"INSERT", "UPDATE", "DELETE"})


class SqlJobStore(JobStore):
    """Everything but the connection: subclasses run one statement in one transaction with ``_run``."""

    clock_sql: str  # SQL expression: seconds since the epoch, the store's clock
    claim_lock: str = ""  # appended to the claim's inner SELECT

    @abstractmethod
    def _run(self, sql: str, args: Sequence[Any] = (), *, durable: bool = True) -> tuple[Rows, int]:
        """Execute one statement (``?`` placeholders, ``{now}`` the clock); rows returned and rows changed.
        ``durable=False``: a write whose loss in a crash of the database is harmless (progress, lease
        renewals, heartbeats): it need not wait for its commit to reach the disk."""

    @functools.cached_property
    def writes(self) -> WriteHealth:
        return WriteHealth(self.where)

    def _tracked(self, sql: str, args: Sequence[Any], durable: bool) -> tuple[Rows, int]:
        """``_run``, noting in ``writes`` whether a write got through."""
        write = sql.lstrip()[:6].upper() in _WRITES
        try:
            rows, changed = self._run(sql, args, durable=durable)
        except StoreUnavailable as exc:
            if write:
                self.writes.failed(str(exc))
            raise
        if write and changed > 0:
            self.writes.wrote()
        return rows, changed

    def _rows(self, sql: str, args: Sequence[Any] = (), *, durable: bool = True) -> Rows:
        return self._tracked(sql, args, durable)[0]

    def _changed(self, sql: str, args: Sequence[Any] = (), *, durable: bool = True) -> int:
        return self._tracked(sql, args, durable)[1]

    def _fmt(self, sql: str) -> str:
        return sql.replace("{now}", self.clock_sql)

    # -- reads ------------------------------------------------------------------------------------------

    def get(self, job_id: str) -> JobRecord | None:
        rows = self._rows(f"SELECT {COLUMNS} FROM jobs WHERE id = ?", (job_id,))
        return record_of(rows[0]) if rows else None

    def get_plan(self, job_id: str) -> dict[str, Any] | None:
        rows = self._rows("SELECT plan FROM jobs WHERE id = ?", (job_id,))
        return json.loads(rows[0][0]) if rows and rows[0][0] is not None else None

    def list(
        self, *, states: Sequence[str] = (), limit: int = 50, offset: int = 0, before: int | None = None
    ) -> Page:
        where: list[str] = []
        args: list[Any] = []
        if states:
            where.append(f"state IN ({','.join('?' * len(states))})")
            args.extend(states)
        clause = f"WHERE {' AND '.join(where)}" if where else ""
        total = self._rows(f"SELECT COUNT(*) FROM jobs {clause}", args)[0][0]
        page_where, page_args = list(where), list(args)
        if before is not None:
            page_where.append("seq < ?")
            page_args.append(before)
            offset = 0
        page_clause = f"WHERE {' AND '.join(page_where)}" if page_where else ""
        rows = self._rows(
            f"SELECT {COLUMNS} FROM jobs {page_clause} ORDER BY seq DESC LIMIT ? OFFSET ?",
            [*page_args, limit + 1, offset],
        )
        items = [record_of(r) for r in rows[:limit]]
        next_cursor = items[-1].seq if len(rows) > limit and items else None
        return Page(items=items, total=int(total), next_cursor=next_cursor)

    def ids_in_state(self, state: JobStateName) -> builtins.list[str]:
        return [r[0] for r in self._rows("SELECT id FROM jobs WHERE state = ? ORDER BY seq", (state,))]

    def counts(self) -> dict[str, int]:
        counts: dict[str, int] = dict.fromkeys(STATES, 0)
        counts.update({s: int(n) for s, n in self._rows("SELECT state, COUNT(*) FROM jobs GROUP BY state")})
        return counts

    def clock(self) -> float:
        return float(self._rows("SELECT {now}")[0][0])

    # -- the API's writes -------------------------------------------------------------------------------

    def create(self, job_id: str, spec: dict[str, Any], now: float) -> JobRecord:
        rows = self._rows(
            f"INSERT INTO jobs (id, state, spec, created_at) VALUES (?, 'queued', ?, ?) RETURNING {COLUMNS}",
            (job_id, to_json(spec), now),
        )
        self.notifier.publish("jobs", {"job": job_id})
        return record_of(rows[0])

    def cancel(self, job_id: str, now: float, reason: str = CANCELLED_REASON) -> CancelResult:
        rows = self._rows(
            "UPDATE jobs SET state='cancelled', finished_at=?, reason=?, lease_expires_at=NULL "
            f"WHERE id=? AND state='queued' RETURNING {COLUMNS}",
            (now, reason, job_id),
        )
        if rows:
            return CancelResult("cancelled", record_of(rows[0]))
        rows = self._rows(
            f"UPDATE jobs SET cancel_requested=TRUE WHERE id=? AND state='running' RETURNING {COLUMNS}",
            (job_id,),
        )
        if rows:
            self.notifier.publish("cancel", {"job": job_id})
            return CancelResult("requested", record_of(rows[0]))
        record = self.get(job_id)
        if record is None:
            return CancelResult("missing", None)
        if record.state == "queued":  # claimed and released between the two updates: try once more
            return self.cancel(job_id, now, reason)
        return CancelResult("finished" if record.finished else "requested", record)

    # -- the coordinators' writes -----------------------------------------------------------------------

    def claim(self, coordinator: str, lease_s: float, now: float) -> JobRecord | None:
        rows = self._rows(
            self._fmt(
                "UPDATE jobs SET state='running', started_at=?, finished_at=NULL, attempts=attempts+1, "
                "coordinator=?, lease_expires_at={now} + ?, cancel_requested=FALSE "
                "WHERE seq = (SELECT seq FROM jobs WHERE state='queued' ORDER BY seq LIMIT 1"
                f"{self.claim_lock}) AND state='queued' RETURNING {COLUMNS}"
            ),
            (now, coordinator, float(lease_s)),
        )
        return record_of(rows[0]) if rows else None

    def mark_running(self, job_id: str, now: float) -> bool:
        return (
            self._changed(
                "UPDATE jobs SET state='running', started_at=?, finished_at=NULL, attempts=attempts+1, "
                "lease_expires_at=NULL, cancel_requested=FALSE WHERE id=? AND state='queued'",
                (now, job_id),
            )
            > 0
        )

    def renew(self, job_id: str, coordinator: str, attempt: int, lease_s: float) -> LeaseStatus:
        rows = self._rows(
            self._fmt(
                "UPDATE jobs SET lease_expires_at={now} + ? "
                "WHERE id=? AND state='running' AND coordinator=? AND attempts=? RETURNING cancel_requested"
            ),
            (float(lease_s), job_id, coordinator, attempt),
            durable=False,
        )
        if not rows:
            return "lost"
        return "cancel" if bool(rows[0][0]) else "held"

    def set_recording(
        self, job_id: str, name: str, *, coordinator: str | None = None, attempt: int | None = None
    ) -> bool:
        fence, args = _fence(coordinator, attempt)
        return (
            self._changed(
                f"UPDATE jobs SET recording=? WHERE id=?{fence}", (name, job_id, *args), durable=False
            )
            > 0
        )

    def save_progress(
        self,
        job_id: str,
        progress: dict[str, Any],
        *,
        coordinator: str | None = None,
        attempt: int | None = None,
    ) -> bool:
        fence, args = _fence(coordinator, attempt)
        return (
            self._changed(
                f"UPDATE jobs SET progress=? WHERE id=? AND state='running'{fence}",
                (to_json(progress), job_id, *args),
                durable=False,
            )
            > 0
        )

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
        assert end.state in FINISHED
        from_states = tuple(from_states)
        sets = [
            "state=?",
            "finished_at=?",
            "reason=?",
            "plan=?",
            "stats=?",
            "summary=?",
            "lease_expires_at=NULL",
        ]
        args: list[Any] = [
            end.state,
            now,
            end.reason,
            None if end.plan is None else to_json(end.plan),
            to_json(end.stats),
            to_json(end.summary),
        ]
        if end.progress is not None:
            sets.append("progress=?")
            args.append(to_json(end.progress))
        if end.recording is not None:
            sets.append("recording=?")
            args.append(end.recording)
        fence, fence_args = _fence(coordinator, attempt)
        return (
            self._changed(
                f"UPDATE jobs SET {', '.join(sets)} WHERE id=? "
                f"AND state IN ({','.join('?' * len(from_states))}){fence}",
                (*args, job_id, *from_states, *fence_args),
            )
            > 0
        )

    def release(self, job_id: str, coordinator: str, attempt: int) -> bool:
        changed = (
            self._changed(
                "UPDATE jobs SET state='queued', started_at=NULL, lease_expires_at=NULL "
                "WHERE id=? AND state='running' AND coordinator=? AND attempts=?",
                (job_id, coordinator, attempt),
            )
            > 0
        )
        if changed:
            self.notifier.publish("jobs", {"job": job_id})
        return changed

    def expire_leases(self, now: float, max_attempts: int) -> builtins.list[Expired]:
        expired: list[Expired] = []
        outcome: Literal["cancelled", "failed", "queued"]
        lapsed = "state='running' AND lease_expires_at IS NOT NULL AND lease_expires_at < {now}"
        for rows, outcome in (
            (
                self._rows(
                    self._fmt(
                        "UPDATE jobs SET state='cancelled', finished_at=?, reason=?, lease_expires_at=NULL "
                        f"WHERE {lapsed} AND cancel_requested RETURNING id, attempts, coordinator"
                    ),
                    (now, CANCELLED_REASON),
                ),
                "cancelled",
            ),
            (
                self._rows(
                    self._fmt(
                        "UPDATE jobs SET state='failed', finished_at=?, reason='', lease_expires_at=NULL "
                        f"WHERE {lapsed} AND attempts >= ? RETURNING id, attempts, coordinator"
                    ),
                    (now, max_attempts),
                ),
                "failed",
            ),
            (
                self._rows(
                    self._fmt(
                        "UPDATE jobs SET state='queued', started_at=NULL, lease_expires_at=NULL "
                        f"WHERE {lapsed} RETURNING id, attempts, coordinator"
                    )
                ),
                "queued",
            ),
        ):
            expired.extend(Expired(job_id, outcome, int(n), owner) for job_id, n, owner in rows)
        for job in expired:
            if job.state == "failed":
                self._changed(
                    "UPDATE jobs SET reason=? WHERE id=? AND state='failed'",
                    (lost_reason(job.attempts), job.id),
                )
        if any(job.state == "queued" for job in expired):
            self.notifier.publish("jobs", {})
        for job in expired:
            if job.state == "queued":
                self.notifier.event(job.id, "state", {"state": "queued", "requeued": True})
            else:
                self.notifier.event(job.id, "end", {"state": job.state})
        return expired

    def recover(
        self, policy: Literal["requeue", "interrupt"], now: float, max_attempts: int | None = None
    ) -> builtins.list[str]:
        rows = self._rows("SELECT id, attempts FROM jobs WHERE state='running' ORDER BY seq")
        for job_id, attempts in rows:
            if policy == "interrupt":
                self.finish(job_id, Ending("failed", reason=INTERRUPTED_REASON), now)
            elif max_attempts is not None and attempts >= max_attempts:
                self.finish(job_id, Ending("failed", reason=lost_reason(int(attempts))), now)
            else:
                self._changed(
                    "UPDATE jobs SET state='queued', started_at=NULL, lease_expires_at=NULL "
                    "WHERE id=? AND state='running'",
                    (job_id,),
                )
        return [r[0] for r in rows]

    # -- progress history (services.jobs.history) ------------------------------------------------------------

    def append_progress(self, job_id: str, attempt: int, sample: dict[str, Any]) -> int:
        elapsed = sample.get("elapsed_s")
        elapsed = (
            float(elapsed) if isinstance(elapsed, int | float) and not isinstance(elapsed, bool) else None
        )
        rows = self._rows(
            "INSERT INTO progress_samples (job_id, attempt, elapsed_s, data) VALUES (?, ?, ?, ?) "
            "RETURNING seq",
            (job_id, attempt, elapsed, to_json({k: v for k, v in sample.items() if k != "elapsed_s"})),
            durable=False,  # a sample lost in a crash of the database leaves a gap in a curve
        )
        return int(rows[0][0])

    def progress_history(
        self, job_id: str, attempt: int, *, after: int = 0, limit: int | None = None
    ) -> builtins.list[ProgressSample]:
        sql = (
            "SELECT seq, attempt, elapsed_s, data FROM progress_samples "
            "WHERE job_id = ? AND attempt = ? AND seq > ? ORDER BY seq"
        )
        args: list[Any] = [job_id, attempt, after]
        if limit is not None:
            sql += " LIMIT ?"
            args.append(limit)
        return [
            ProgressSample(int(seq), int(att), elapsed, json.loads(data))
            for seq, att, elapsed, data in self._rows(sql, args)
        ]

    # -- coordinators -----------------------------------------------------------------------------------

    def heartbeat(self, info: CoordinatorInfo) -> None:
        self._changed(
            self._fmt(
                "INSERT INTO coordinators (id, host, pid, started_at, seen_at, max_running, running, "
                "workers) VALUES (?, ?, ?, ?, {now}, ?, ?, ?) ON CONFLICT (id) DO UPDATE SET seen_at={now}, "
                "max_running=excluded.max_running, running=excluded.running, workers=excluded.workers"
            ),
            (
                info.id,
                info.host,
                info.pid,
                info.started_at,
                info.max_running,
                to_json(info.running),
                to_json(info.workers),
            ),
            durable=False,
        )

    def coordinators(self, max_age_s: float) -> builtins.list[CoordinatorInfo]:
        rows = self._rows(
            self._fmt(
                "SELECT id, host, pid, started_at, seen_at, max_running, running, workers, {now} - seen_at "
                "FROM coordinators WHERE seen_at >= {now} - ? ORDER BY started_at, id"
            ),
            (float(max_age_s),),
        )
        return [
            CoordinatorInfo(
                id=r[0],
                host=r[1],
                pid=int(r[2]),
                started_at=float(r[3]),
                seen_at=float(r[4]),
                max_running=int(r[5]),
                running=json.loads(r[6]),
                workers=json.loads(r[7]),
                age_s=max(0.0, float(r[8])),
            )
            for r in rows
        ]

    def remove_coordinator(self, coordinator: str) -> None:
        self._changed("DELETE FROM coordinators WHERE id=?", (coordinator,))


def _fence(coordinator: str | None, attempt: int | None) -> tuple[str, tuple[Any, ...]]:
    """The condition that makes a coordinator's write land only on its own run of the job."""
    if coordinator is None:
        return "", ()
    assert attempt is not None
    return " AND coordinator=? AND attempts=?", (coordinator, attempt)


def record_of(row: Sequence[Any]) -> JobRecord:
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
        coordinator,
        lease,
        cancel_requested,
        recording,
    ) = row
    return JobRecord(
        seq=int(seq),
        id=job_id,
        state=state,
        spec=json.loads(spec),
        progress=json.loads(progress),
        reason=reason,
        has_plan=bool(has_plan),
        stats=json.loads(stats),
        summary=json.loads(summary),
        attempts=int(attempts),
        created_at=created,
        started_at=started,
        finished_at=finished,
        coordinator=coordinator,
        lease_expires_at=lease,
        cancel_requested=bool(cancel_requested),
        recording=recording,
    )
