"""The job store's schema, version by version, for both dialects (SQLite and PostgreSQL).

Version 1 is the schema of the first job service (one SQLite file). Version 2 adds the progress history
(``progress_samples``: throttled samples of each run, services.jobs.history). Version 3 adds what several
coordinators on one database need: the coordinator holding a running job and when its lease expires, a
durable cancel request, the recording file of each job and a table of live coordinators. A store is
upgraded one version at a time, in order; a store written by a newer etamp is refused, never guessed at.

SQLite keeps its version in ``PRAGMA user_version`` and is upgraded when it is opened (one process owns the
file). PostgreSQL keeps it in ``etamp_schema`` and is upgraded only by ``etamp db migrate`` (many processes
share the database; a coordinator of an older release must not find its tables changed under it).
"""

from __future__ import annotations

from typing import Literal

Dialect = Literal["sqlite", "postgresql"]

LATEST = 3

_JOBS_V1 = {
    "sqlite": """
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
)""",
    "postgresql": """
CREATE TABLE IF NOT EXISTS jobs (
    seq BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    id TEXT NOT NULL UNIQUE,
    state TEXT NOT NULL CHECK (state IN ('queued','running','succeeded','failed','cancelled')),
    spec TEXT NOT NULL,
    progress TEXT NOT NULL DEFAULT '{}',
    reason TEXT,
    plan TEXT,
    stats TEXT NOT NULL DEFAULT '{}',
    summary TEXT NOT NULL DEFAULT '{}',
    attempts INTEGER NOT NULL DEFAULT 0,
    created_at DOUBLE PRECISION NOT NULL,
    started_at DOUBLE PRECISION,
    finished_at DOUBLE PRECISION
)""",
}

_V2_PROGRESS = {
    "sqlite": """
CREATE TABLE IF NOT EXISTS progress_samples (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id TEXT NOT NULL,
    attempt INTEGER NOT NULL,
    elapsed_s REAL,
    data TEXT NOT NULL
)""",
    "postgresql": """
CREATE TABLE IF NOT EXISTS progress_samples (
    seq BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    job_id TEXT NOT NULL,
    attempt INTEGER NOT NULL,
    elapsed_s DOUBLE PRECISION,
    data TEXT NOT NULL
)""",
}

_V3_COORDINATORS = {
    "sqlite": """
CREATE TABLE IF NOT EXISTS coordinators (
    id TEXT PRIMARY KEY,
    host TEXT NOT NULL,
    pid INTEGER NOT NULL,
    started_at REAL NOT NULL,
    seen_at REAL NOT NULL,
    max_running INTEGER NOT NULL,
    running TEXT NOT NULL DEFAULT '[]',
    workers TEXT NOT NULL DEFAULT '[]'
)""",
    "postgresql": """
CREATE TABLE IF NOT EXISTS coordinators (
    id TEXT PRIMARY KEY,
    host TEXT NOT NULL,
    pid INTEGER NOT NULL,
    started_at DOUBLE PRECISION NOT NULL,
    seen_at DOUBLE PRECISION NOT NULL,
    max_running INTEGER NOT NULL,
    running TEXT NOT NULL DEFAULT '[]',
    workers TEXT NOT NULL DEFAULT '[]'
)""",
}

_REAL = {"sqlite": "REAL", "postgresql": "DOUBLE PRECISION"}
_BOOL_FALSE = {"sqlite": "INTEGER NOT NULL DEFAULT 0", "postgresql": "BOOLEAN NOT NULL DEFAULT FALSE"}


def steps(dialect: Dialect) -> dict[int, list[str]]:
    """The statements that take a store from version N-1 to N, keyed by N."""
    return {
        1: [_JOBS_V1[dialect], "CREATE INDEX IF NOT EXISTS jobs_state_seq ON jobs (state, seq)"],
        2: [
            _V2_PROGRESS[dialect],
            "CREATE INDEX IF NOT EXISTS progress_samples_job ON progress_samples (job_id, attempt, seq)",
        ],
        3: [
            "ALTER TABLE jobs ADD COLUMN coordinator TEXT",
            f"ALTER TABLE jobs ADD COLUMN lease_expires_at {_REAL[dialect]}",
            f"ALTER TABLE jobs ADD COLUMN cancel_requested {_BOOL_FALSE[dialect]}",
            "ALTER TABLE jobs ADD COLUMN recording TEXT",
            # the lease sweep looks only at running jobs
            "CREATE INDEX IF NOT EXISTS jobs_running_lease ON jobs (lease_expires_at) "
            "WHERE state = 'running'",
            _V3_COORDINATORS[dialect],
        ],
    }


class SchemaError(RuntimeError):
    """The store's schema is not the one this etamp uses; the message says what to run."""


def newer_store_message(where: str, found: int) -> str:
    return (
        f"{where} has schema version {found}, written by a newer etamp (this one knows versions up to "
        f"{LATEST}): upgrade etamp on this machine, or point it at another store"
    )


def older_store_message(where: str, found: int, migrate_hint: str) -> str:
    state = "no etamp tables" if found == 0 else f"schema version {found}"
    return f"{where} has {state}; this etamp needs version {LATEST}: {migrate_hint}"
