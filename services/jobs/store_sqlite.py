"""The embedded job store: one SQLite file in WAL mode, owned by one ``etamp serve``.

One connection is shared behind a lock; every statement is short, and a crash loses nothing committed (WAL
keeps committed transactions across a process crash). The file is locked (``flock``) for as long as the
store is open: a second service on the same data directory would run the same queued jobs twice. Its
schema is upgraded when the file is opened (services.jobs.migrations); a file from a newer etamp is refused.
"""

from __future__ import annotations

import fcntl
import sqlite3
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from services.jobs import migrations
from services.jobs.notify import LocalNotifier, Notifier
from services.jobs.store import StoreFull, StoreLocked, StoreUnavailable
from services.jobs.store_sql import Rows, SqlJobStore


class SqliteJobStore(SqlJobStore):
    dialect = "sqlite"
    shared = False
    clock_sql = "((julianday('now') - 2440587.5) * 86400.0)"

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.where = str(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock_file = open(self.path.with_suffix(".lock"), "w")  # noqa: SIM115 (held until close)
        try:
            fcntl.flock(self._lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock_file.close()
            raise StoreLocked(
                f"{self.path.parent} is in use by another running service; stop it or choose --data-dir"
            ) from None
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=10)
            self._lock = threading.Lock()
            with self._lock:
                self._db.execute("PRAGMA journal_mode=WAL")
                self._db.execute("PRAGMA synchronous=NORMAL")
                self._migrate()
        except BaseException:
            self._unlock()
            raise
        self._notifier = LocalNotifier()

    @property
    def notifier(self) -> Notifier:
        return self._notifier

    def schema_version(self) -> int:
        with self._lock:
            return int(self._db.execute("PRAGMA user_version").fetchone()[0])

    def _migrate(self) -> None:
        found = int(self._db.execute("PRAGMA user_version").fetchone()[0])
        if (
            found == 0
            and self._db.execute("SELECT 1 FROM sqlite_master WHERE type='table' AND name='jobs'").fetchone()
        ):
            found = 1  # a file of the very first release, before it set user_version
        if found > migrations.LATEST:
            raise migrations.SchemaError(migrations.newer_store_message(str(self.path), found))
        for version, statements in sorted(migrations.steps("sqlite").items()):
            if version <= found:
                continue
            self._db.execute("BEGIN IMMEDIATE")
            try:
                for statement in statements:
                    self._db.execute(statement)
                self._db.execute(f"PRAGMA user_version={version}")
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise

    def _run(self, sql: str, args: Sequence[Any] = (), *, durable: bool = True) -> tuple[Rows, int]:
        # WAL with synchronous=NORMAL: no commit waits for the disk (a power cut may lose the last ones)
        with self._lock:
            try:
                cur = self._db.execute(self._fmt(sql), tuple(args))
                rows = cur.fetchall() if cur.description else []
            except sqlite3.OperationalError as exc:
                raise self._unavailable(exc) from None
            return rows, cur.rowcount

    def _unavailable(self, exc: sqlite3.OperationalError) -> Exception:
        """The store's own error for what SQLite reports about its file; other errors stay as they are
        (a bug in a statement)."""
        text = str(exc)
        if "disk is full" in text or getattr(exc, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL:
            return StoreFull(
                f"{self.path} cannot be written: the disk holding it is full ({text}); free space on "
                f"that filesystem (df {self.path.parent}): queued and running jobs resume by themselves"
            )
        if "locked" in text or "disk I/O error" in text or "unable to open" in text:
            return StoreUnavailable(f"{self.path} failed: {text}")
        return exc

    def close(self) -> None:
        self._notifier.close()
        with self._lock:
            self._db.close()
        self._unlock()

    def _unlock(self) -> None:
        fcntl.flock(self._lock_file, fcntl.LOCK_UN)
        self._lock_file.close()
