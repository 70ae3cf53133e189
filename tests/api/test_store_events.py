"""Pure-logic tests of the store's state transitions and the event buffer."""

from __future__ import annotations

import asyncio
import math

import pytest

from api.events import BUFFER, EventHub
from api.store import INTERRUPTED_REASON, StoreLocked
from api.store_sqlite import SqliteJobStore as JobStore


def test_state_changes_happen_once(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    store.create("a", {"task": {"family": "transport"}}, 1.0)
    assert store.mark_running("a", 2.0)
    assert not store.mark_running("a", 3.0), "a running job is not started twice"
    assert store.finish("a", "succeeded", 4.0, plan={"actions": []}, summary={"cost": 1.5})
    assert not store.finish("a", "failed", 5.0, reason="late"), "a finished job stays finished"
    rec = store.get("a")
    assert rec.state == "succeeded" and rec.has_plan and rec.summary == {"cost": 1.5} and rec.attempts == 1
    store.create("b", {}, 6.0)
    assert store.finish("b", "cancelled", 7.0, from_states=("queued",))
    assert not store.mark_running("b", 8.0), "a cancelled queued job never starts"
    store.close()


def test_recover_requeues_or_interrupts(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    for job_id in ("a", "b", "c"):
        store.create(job_id, {}, 1.0)
    store.mark_running("b", 2.0)
    assert store.recover("requeue", 3.0) == ["b"]
    assert store.ids_in_state("queued") == ["a", "b", "c"], "re-queued in its place"
    store.mark_running("a", 4.0)
    assert store.recover("interrupt", 5.0) == ["a"]
    assert store.get("a").state == "failed" and store.get("a").reason == INTERRUPTED_REASON
    store.close()


def test_one_store_per_data_dir(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    with pytest.raises(StoreLocked, match="in use by another running service"):
        JobStore(tmp_path / "jobs.sqlite3")
    store.close()
    JobStore(tmp_path / "jobs.sqlite3").close()


def test_progress_is_stored_as_browser_safe_json(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    store.create("a", {}, 1.0)
    store.mark_running("a", 2.0)
    store.save_progress(
        "a", {"best_cost": math.inf, "nested": {"x": math.nan}, "obj": object.__new__(object)}
    )
    p = store.get("a").progress
    assert p["best_cost"] is None and p["nested"]["x"] is None and isinstance(p["obj"], str)
    store.close()


def test_slow_subscriber_drops_old_progress_but_never_the_end():
    async def scenario():
        hub = EventHub()
        hub.bind(asyncio.get_running_loop())
        with hub.subscribe("j") as sub:
            hub.publish("j", "state", {"state": "running"})
            for i in range(BUFFER * 3):
                hub.publish("j", "progress", {"i": i})
            hub.publish("j", "end", {"state": "succeeded"})
            await asyncio.sleep(0.01)  # let call_soon_threadsafe deliver
            got = []
            while (event := await sub.get(timeout=0.1)) is not None:
                got.append(event)
        assert got[0].kind == "state" and got[-1].kind == "end"
        progress = [e.data["i"] for e in got if e.kind == "progress"]
        assert len(progress) < BUFFER and progress[-1] == BUFFER * 3 - 1
        assert hub.subscribers("j") == 0

    asyncio.run(scenario())
