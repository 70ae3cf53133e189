"""The shared job store: a PostgreSQL database (psycopg 3, a connection pool) for any number of API
replicas and ``etamp coordinator`` processes.

Claims use ``SELECT ... FOR UPDATE SKIP LOCKED``, so concurrent coordinators take different jobs without
waiting on each other; leases use the server's clock. Signals between processes go by LISTEN/NOTIFY
(services.jobs.notify). The schema is changed only by ``etamp db migrate`` (:func:`migrate`), which holds an
advisory lock; opening a database at another version is refused with the command to run.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from services.jobs import migrations
from services.jobs.notify import Notifier, PostgresNotifier
from services.jobs.store import StoreFull, StoreUnavailable, redact
from services.jobs.store_sql import Rows, SqlJobStore
from services.version import version as etamp_version

log = logging.getLogger(__name__)

CONNECT_TIMEOUT_S = 5
MIGRATE_LOCK = 0x6574616D70  # 'etamp': one migration at a time per database
DISK_FULL = "53100"  # SQLSTATE disk_full


def _psycopg() -> Any:
    try:
        import psycopg
    except ImportError as exc:  # pragma: no cover - a dependency of etamp
        raise StoreUnavailable(
            f"the PostgreSQL driver is not installed ({exc}); pip install 'psycopg[binary,pool]'"
        ) from exc
    return psycopg


def connect(url: str, password: str | None = None) -> Any:
    """One autocommit connection, or StoreUnavailable with the server's own words."""
    psycopg = _psycopg()
    kwargs: dict[str, Any] = {
        "autocommit": True,
        "connect_timeout": CONNECT_TIMEOUT_S,
        "application_name": "etamp",
    }
    if password is not None:
        kwargs["password"] = password
    try:
        return psycopg.connect(url, **kwargs)
    except psycopg.Error as exc:
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise StoreUnavailable(
            f"cannot connect to the job database {redact(url)}: {detail}; check that it is running and that "
            "--db (ETAMP_DB) and the password (--db-password-file, ETAMP_DB_PASSWORD_FILE) are right"
        ) from None


def schema_version(conn: Any) -> int:
    """0 for a database without etamp's tables."""
    row = conn.execute("SELECT to_regclass('etamp_schema') IS NOT NULL").fetchone()
    if not row[0]:
        return 0
    row = conn.execute("SELECT COALESCE(MAX(version), 0) FROM etamp_schema").fetchone()
    return int(row[0])


def migrate(url: str, password: str | None = None, *, target: int = migrations.LATEST) -> tuple[int, int]:
    """Bring the database to ``target`` (default: the latest version); returns (before, after)."""
    if target > migrations.LATEST:
        raise ValueError(f"schema version {target} does not exist (latest {migrations.LATEST})")
    conn = connect(url, password)
    try:
        with conn.transaction():
            conn.execute("SELECT pg_advisory_xact_lock(%s)", (MIGRATE_LOCK,))
            conn.execute(
                "CREATE TABLE IF NOT EXISTS etamp_schema (version INTEGER PRIMARY KEY, "
                "applied_at TIMESTAMPTZ NOT NULL DEFAULT now(), etamp_version TEXT NOT NULL)"
            )
            before = schema_version(conn)
            if before > migrations.LATEST:
                raise migrations.SchemaError(
                    migrations.newer_store_message(f"the database {redact(url)}", before)
                )
            for version, statements in sorted(migrations.steps("postgresql").items()):
                if before < version <= target:
                    for statement in statements:
                        conn.execute(statement)
                    conn.execute(
                        "INSERT INTO etamp_schema (version, etamp_version) VALUES (%s, %s)",
                        (version, etamp_version()),
                    )
            return before, max(before, target)
    finally:
        conn.close()


class PostgresJobStore(SqlJobStore):
    dialect = "postgresql"
    shared = True
    clock_sql = "EXTRACT(EPOCH FROM clock_timestamp())::double precision"
    claim_lock = " FOR UPDATE SKIP LOCKED"

    def __init__(
        self,
        url: str,
        *,
        password: str | None = None,
        auto_migrate: bool = False,
        min_size: int = 1,
        max_size: int = 8,
    ) -> None:
        self.url = url
        self.where = f"the database {redact(url)}"
        self._password = password
        if auto_migrate:
            migrate(url, password)
        conn = connect(url, password)  # a clear message when it cannot be reached, before the pool retries
        try:
            found = schema_version(conn)
        finally:
            conn.close()
        if found > migrations.LATEST:
            raise migrations.SchemaError(migrations.newer_store_message(self.where, found))
        if found < migrations.LATEST:
            raise migrations.SchemaError(
                migrations.older_store_message(
                    self.where,
                    found,
                    f"run `etamp db migrate --db {redact(url)}` (back the database up first)",
                )
            )
        from psycopg_pool import ConnectionPool

        kwargs: dict[str, Any] = {
            "autocommit": True,
            "connect_timeout": CONNECT_TIMEOUT_S,
            "application_name": "etamp",
        }
        if password is not None:
            kwargs["password"] = password
        # no check on each checkout (a round trip per statement): a connection found broken is replaced and
        # the statement sent once more on a new one (_run)
        self._pool = ConnectionPool(
            url,
            kwargs=kwargs,
            min_size=min_size,
            max_size=max_size,
            open=False,
            name="etamp-store",
            timeout=10.0,
        )
        # writes whose loss in a database crash is harmless (progress, renewals, heartbeats, signals) do not
        # wait for the disk: a second pool whose sessions commit asynchronously
        relaxed = {**kwargs, "options": "-c synchronous_commit=off"}
        self._relaxed = ConnectionPool(
            url,
            kwargs=relaxed,
            min_size=1,
            max_size=max(2, max_size // 2),
            open=False,
            name="etamp-store-relaxed",
            timeout=10.0,
        )
        self._pool.open(wait=True, timeout=10.0)
        self._relaxed.open(wait=True, timeout=10.0)
        self._notifier = PostgresNotifier(lambda: connect(url, password), self._notify)

    @property
    def notifier(self) -> Notifier:
        return self._notifier

    def _notify(self, channel: str, text: str) -> None:
        self._run("SELECT pg_notify(?, ?)", (channel, text), durable=False)

    def _run(self, sql: str, args: Sequence[Any] = (), *, durable: bool = True) -> tuple[Rows, int]:
        psycopg = _psycopg()
        from psycopg_pool import PoolTimeout

        statement = self._fmt(sql).replace("?", "%s")
        pool = self._pool if durable else self._relaxed
        for attempt in (1, 2):
            try:
                with pool.connection() as conn:
                    try:
                        cur = conn.execute(statement, tuple(args))
                    except psycopg.OperationalError:
                        if attempt == 1 and conn.broken:  # a connection from before a database restart
                            continue
                        raise
                    rows = cur.fetchall() if cur.description else []
                    return rows, cur.rowcount
            except PoolTimeout as exc:
                raise StoreUnavailable(
                    f"{self.where} is unreachable (no connection within 10 s): {exc}"
                ) from None
            except psycopg.OperationalError as exc:
                detail = str(exc).strip() or type(exc).__name__
                if getattr(exc, "sqlstate", None) == DISK_FULL:
                    raise StoreFull(
                        f"{self.where} cannot write: the database server's disk is full ({detail}); free "
                        "space there: queued and running jobs resume by themselves"
                    ) from None
                raise StoreUnavailable(f"{self.where} failed: {detail}") from None
        raise StoreUnavailable(f"{self.where} dropped two connections in a row")

    def close(self) -> None:
        self._notifier.close()
        self._pool.close()
        self._relaxed.close()
