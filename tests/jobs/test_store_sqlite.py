"""What only the SQLite store does: one owner per file, state changes without a coordinator's claim, and a
progress history that survives reopening the file. The rest of the store's behaviour is
tests/jobs/test_store_shared.py, on both stores."""

from __future__ import annotations

import pytest

from services.jobs.store import Ending, StoreLocked
from services.jobs.store_sqlite import SqliteJobStore as JobStore


def test_state_changes_happen_once(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    store.create("a", {"task": {"family": "transport"}}, 1.0)
    assert store.mark_running("a", 2.0)
    assert not store.mark_running("a", 3.0), "a running job is not started twice"
    assert store.finish("a", Ending("succeeded", plan={"actions": []}, summary={"cost": 1.5}), 4.0)
    assert not store.finish("a", Ending("failed", reason="late"), 5.0), "a finished job stays finished"
    rec = store.get("a")
    assert rec.state == "succeeded" and rec.has_plan and rec.summary == {"cost": 1.5} and rec.attempts == 1
    store.create("b", {}, 6.0)
    assert store.finish("b", Ending("cancelled"), 7.0, from_states=("queued",))
    assert not store.mark_running("b", 8.0), "a cancelled queued job never starts"
    store.close()


def test_one_store_per_data_dir(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    with pytest.raises(StoreLocked, match="in use by another running service"):
        JobStore(tmp_path / "jobs.sqlite3")
    store.close()
    JobStore(tmp_path / "jobs.sqlite3").close()


def test_the_progress_history_survives_reopening(tmp_path) -> None:
    store = JobStore(tmp_path / "jobs.sqlite3")
    seqs = [store.append_progress("j1", 1, {"elapsed_s": float(i), "iterations": i}) for i in range(3)]
    store.close()
    reopened = JobStore(tmp_path / "jobs.sqlite3")  # a restart of the service
    try:
        assert [s.seq for s in reopened.progress_history("j1", 1)] == seqs
    finally:
        reopened.close()
