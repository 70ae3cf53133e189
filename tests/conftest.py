"""Shared test configuration: every test runs from the repository root with the repo on sys.path."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("RERUN_TELEMETRY", "false")


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def pg_cluster():
    """A private PostgreSQL cluster (bench.pgcluster) for the whole run, started on first use."""
    from bench.pgcluster import PgCluster

    cluster = PgCluster(durable=False).start()
    yield cluster
    cluster.stop()


@pytest.fixture
def pg_url(pg_cluster):
    """A fresh database at the current schema version, dropped after the test."""
    from services.jobs.store_postgres import migrate

    url = pg_cluster.create_database()
    migrate(url)
    yield url
    pg_cluster.drop_database(url)


@pytest.fixture
def pg_empty_url(pg_cluster):
    """A fresh database without etamp's tables."""
    url = pg_cluster.create_database()
    yield url
    pg_cluster.drop_database(url)
