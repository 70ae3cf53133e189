"""The ``--db`` flags shared by ``etamp serve``, ``etamp coordinator`` and ``etamp db``, and opening the
store they name with errors a person can act on (each its own exit code)."""

from __future__ import annotations

import argparse
from pathlib import Path

from services.errors import CliError
from services.jobs.migrations import SchemaError
from services.jobs.settings import JobSettings
from services.jobs.store import JobStore, StoreLocked, StoreUnavailable
from services.jobs.stores import open_store

EXIT_DB_UNREACHABLE = 3
EXIT_DB_SCHEMA = 4


def add_db_arguments(parser: argparse.ArgumentParser, *, required_hint: str = "") -> None:
    parser.add_argument(
        "--db",
        metavar="URL",
        help="the job store (or ETAMP_DB): postgresql://USER@HOST[:PORT]/DB, shared by API replicas and "
        f"coordinators, or sqlite:///PATH{required_hint}",
    )
    parser.add_argument(
        "--db-password-file",
        type=Path,
        metavar="FILE",
        help="file holding the database user's password (or ETAMP_DB_PASSWORD_FILE / ETAMP_DB_PASSWORD)",
    )


def open_checked(settings: JobSettings) -> JobStore:
    """The store of ``settings``; CliError (exit 2, 3 or 4) when it is locked, unreachable or at another
    schema version."""
    try:
        return open_store(settings.db or settings.db_path, password=settings.db_secret)
    except StoreLocked as exc:
        raise CliError(str(exc)) from None
    except StoreUnavailable as exc:
        raise CliError(str(exc), code=EXIT_DB_UNREACHABLE) from None
    except SchemaError as exc:
        raise CliError(str(exc), code=EXIT_DB_SCHEMA) from None
    except OSError as exc:
        raise CliError(f"cannot open the job store {settings.db_path}: {exc.strerror or exc}") from None
