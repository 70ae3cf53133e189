"""Which job store a URL names, opened: the one module that knows both implementations (services.jobs.store
is their interface and imports neither)."""

from __future__ import annotations

from pathlib import Path

from services.jobs.store import JobStore, parse_db_url


def open_store(url: str | Path, *, password: str | None = None, migrate: bool | None = None) -> JobStore:
    """The store behind ``url`` (a ``DbUrl`` form, or a plain path to a SQLite file).

    SQLite files are created and upgraded as they are opened; a PostgreSQL database must be at the current
    schema version (``etamp db migrate``) unless ``migrate`` is true."""
    if isinstance(url, Path):
        from services.jobs.store_sqlite import SqliteJobStore

        return SqliteJobStore(url)
    db = parse_db_url(url)
    if db.dialect == "sqlite":
        from services.jobs.store_sqlite import SqliteJobStore

        assert db.path is not None
        return SqliteJobStore(db.path)
    from services.jobs.store_postgres import PostgresJobStore

    return PostgresJobStore(db.url, password=password, auto_migrate=bool(migrate))
