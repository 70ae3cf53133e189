"""``etamp db migrate --db URL`` and ``etamp db status --db URL``: the job store's schema version.

A SQLite file is upgraded whenever ``etamp serve`` opens it; ``migrate`` does it ahead of time. A
PostgreSQL database is upgraded only here (one migration at a time, under an advisory lock, each version in
one transaction); API and coordinator processes refuse a database at another version with this command in
the message. ``status`` prints the version, the jobs by state and the live coordinators; it exits 4 when the
store needs ``migrate`` (or was written by a newer etamp), 3 when the database cannot be reached.
"""

from __future__ import annotations

import argparse
import sys

from services.errors import CliError
from services.jobs import migrations
from services.jobs.db_args import EXIT_DB_SCHEMA, EXIT_DB_UNREACHABLE, add_db_arguments, open_checked
from services.jobs.settings import JobSettings, SettingsError
from services.jobs.store import StoreUnavailable, parse_db_url, redact


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    for name, text in (
        ("migrate", "create the schema or upgrade it to this etamp's version"),
        ("status", "schema version, jobs by state, live coordinators"),
    ):
        p = sub.add_parser(name, help=text, description=text)
        add_db_arguments(p, required_hint=" (required)")


def run(args: argparse.Namespace) -> int:
    try:
        settings = JobSettings.load(db=args.db, db_password_file=args.db_password_file)
    except SettingsError as exc:
        raise CliError(str(exc)) from None
    if settings.db is None:
        raise CliError("give the store: --db postgresql://USER@HOST/DB or --db sqlite:///PATH (or ETAMP_DB)")
    db = parse_db_url(settings.db)
    if args.action == "migrate":
        return _migrate(settings, db.dialect)
    return _status(settings)


def _migrate(settings: JobSettings, dialect: str) -> int:
    assert settings.db is not None
    if dialect == "sqlite":
        from services.jobs.store_sqlite import SqliteJobStore

        before = _sqlite_version(settings)
        store = open_checked(settings)  # opening upgrades the file
        assert isinstance(store, SqliteJobStore)
        after = store.schema_version()
        store.close()
    else:
        from services.jobs.store_postgres import migrate

        try:
            before, after = migrate(settings.db, settings.db_secret)
        except StoreUnavailable as exc:
            raise CliError(str(exc), code=EXIT_DB_UNREACHABLE) from None
        except migrations.SchemaError as exc:
            raise CliError(str(exc), code=EXIT_DB_SCHEMA) from None
    where = redact(settings.db)
    if before == after:
        print(f"etamp db: {where} is at schema version {after} (current); nothing to do")
    else:
        print(f"etamp db: {where}: schema version {before} -> {after}")
    return 0


def _sqlite_version(settings: JobSettings) -> int:
    import sqlite3

    path = settings.db_path
    if not path.exists():
        return 0
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            return int(db.execute("PRAGMA user_version").fetchone()[0])
        finally:
            db.close()
    except sqlite3.Error as exc:
        raise CliError(f"{path} is not a job store: {exc}") from None


def _status(settings: JobSettings) -> int:
    if not settings.shared_store:
        return _sqlite_status(settings)
    try:
        store = open_checked(settings)
    except CliError as exc:
        if exc.code == EXIT_DB_SCHEMA:
            print(f"etamp db: {exc}", file=sys.stderr)
            return EXIT_DB_SCHEMA
        raise
    try:
        counts = store.counts()
        coordinators = store.coordinators(max_age_s=2 * settings.lease_s)
    finally:
        store.close()
    print(f"store: {store.where} (postgresql), schema version {migrations.LATEST} (current)")
    print("jobs: " + ", ".join(f"{state} {n}" for state, n in counts.items()))
    print(f"coordinators live: {len(coordinators)}")
    for c in coordinators:
        print(
            f"  {c.id} on {c.host} (pid {c.pid}): {len(c.running)}/{c.max_running} running, "
            f"seen {c.age_s:.1f} s ago"
        )
    return 0


def _sqlite_status(settings: JobSettings) -> int:
    """Read-only: the file may belong to a running service (which holds its lock)."""
    import sqlite3

    path = settings.db_path
    if not path.exists():
        raise CliError(f"{path} does not exist (etamp serve creates it; so does etamp db migrate)")
    version = _sqlite_version(settings)
    if version != migrations.LATEST:
        remedy = (
            "newer: upgrade etamp"
            if version > migrations.LATEST
            else "upgraded when etamp serve opens it, or by etamp db migrate"
        )
        print(
            f"etamp db: {path} has schema version {version}; this etamp uses {migrations.LATEST} ({remedy})",
            file=sys.stderr,
        )
        return EXIT_DB_SCHEMA
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        rows = db.execute("SELECT state, COUNT(*) FROM jobs GROUP BY state").fetchall()
    finally:
        db.close()
    counts = {state: 0 for state in ("queued", "running", "succeeded", "failed", "cancelled")}
    counts.update(dict(rows))
    print(f"store: {path} (sqlite), schema version {version} (current)")
    print("jobs: " + ", ".join(f"{state} {n}" for state, n in counts.items()))
    return 0
