"""One store test suite, run against both implementations: the SQLite file and PostgreSQL (a private
cluster, tests/conftest.py). Every behaviour the queue and the coordinators rely on is here.

Leases run on the store's own clock, which a test cannot advance; a lease that has run out is made by
giving it a negative length (its end lies in the past at once), so no test sleeps for a lease to pass."""

from __future__ import annotations

import sqlite3
import threading

import pytest

from services.jobs import migrations
from services.jobs.store import CANCELLED_REASON, INTERRUPTED_REASON, CoordinatorInfo, Ending, JobStore
from services.jobs.store_sqlite import SqliteJobStore
from services.jobs.stores import open_store
from tests.api.process_support import wait_for


@pytest.fixture(params=["sqlite", "postgresql"])
def make_store(request, tmp_path):
    """make_store() opens (another handle on) the same store; all are closed at the end."""
    opened: list[JobStore] = []
    if request.param == "sqlite":
        path = tmp_path / "jobs.sqlite3"

        def make() -> JobStore:
            # one SQLite file has one owner: a second handle is the same object
            if not opened:
                opened.append(SqliteJobStore(path))
            return opened[0]
    else:
        url = request.getfixturevalue("pg_url")

        def make() -> JobStore:
            store = open_store(url)
            opened.append(store)
            return store

    yield make
    for store in opened:
        store.close()


@pytest.fixture
def store(make_store) -> JobStore:
    return make_store()


def _jobs(store: JobStore, *ids: str) -> None:
    for i, job_id in enumerate(ids):
        store.create(job_id, {"task": {"family": "transport"}, "n": i}, 1.0 + i)


def test_create_read_list_and_count(store):
    _jobs(store, "a", "b", "c")
    rec = store.get("b")
    assert rec.state == "queued" and rec.spec["n"] == 1 and rec.attempts == 0 and not rec.has_plan
    assert store.get("nope") is None
    page = store.list(limit=2)
    assert [r.id for r in page.items] == ["c", "b"] and page.total == 3 and page.next_cursor is not None
    assert [r.id for r in store.list(limit=2, before=page.next_cursor).items] == ["a"]
    assert [r.id for r in store.list(limit=5, offset=1).items] == ["b", "a"]
    assert store.ids_in_state("queued") == ["a", "b", "c"]
    assert store.counts() == {"queued": 3, "running": 0, "succeeded": 0, "failed": 0, "cancelled": 0}
    assert store.list(states=["running"]).total == 0


def test_claims_take_the_oldest_job_once(store):
    _jobs(store, "a", "b")
    first = store.claim("c1", 30, 5.0)
    assert first.id == "a" and first.state == "running" and first.attempts == 1 and first.coordinator == "c1"
    assert first.started_at == 5.0 and first.lease_expires_at > store.clock() + 25
    assert store.claim("c2", 30, 5.0).id == "b"
    assert store.claim("c1", 30, 5.0) is None, "nothing left"
    assert not store.mark_running("a", 6.0), "a running job is not started twice"


def test_state_changes_happen_once_and_writes_are_fenced(store):
    _jobs(store, "a")
    job = store.claim("c1", 30, 2.0)
    assert not store.save_progress("a", {"i": 1}, coordinator="c2", attempt=1), "not c2's run"
    assert not store.save_progress("a", {"i": 1}, coordinator="c1", attempt=2), "not this attempt"
    assert store.save_progress("a", {"i": 1}, coordinator="c1", attempt=job.attempts)
    assert store.set_recording("a", "a.rrd", coordinator="c1", attempt=1)
    assert not store.finish("a", Ending("succeeded"), 3.0, coordinator="c2", attempt=1)
    end = Ending("succeeded", plan={"actions": []}, summary={"cost": 1.5})
    assert store.finish("a", end, 3.0, coordinator="c1", attempt=1)
    assert not store.finish("a", Ending("failed", reason="late"), 4.0), "a finished job stays finished"
    rec = store.get("a")
    assert rec.state == "succeeded" and rec.has_plan and rec.summary == {"cost": 1.5}
    assert rec.progress == {"i": 1} and rec.recording == "a.rrd" and rec.lease_expires_at is None
    assert rec.coordinator == "c1", "the store remembers which coordinator ran it"
    assert store.get_plan("a") == {"actions": []}


def test_cancel_queued_running_finished_missing(store):
    _jobs(store, "q", "r")
    store.claim("c1", 30, 2.0)  # takes q
    store.claim("c1", 30, 2.0)  # takes r
    store.create("q2", {}, 3.0)
    res = store.cancel("q2", 4.0)
    assert (
        res.outcome == "cancelled"
        and res.record.state == "cancelled"
        and res.record.reason == CANCELLED_REASON
    )
    assert store.claim("c2", 30, 5.0) is None, "a cancelled queued job never starts"
    res = store.cancel("r", 5.0)
    assert res.outcome == "requested" and res.record.state == "running" and res.record.cancel_requested
    assert store.renew("r", "c1", 1, 30) == "cancel", "the coordinator hears of it at its next renewal"
    assert store.renew("q", "c1", 1, 30) == "held"
    store.finish("r", Ending("cancelled", reason=CANCELLED_REASON), 6.0, coordinator="c1", attempt=1)
    assert store.cancel("r", 7.0).outcome == "finished"
    assert store.cancel("nope", 7.0).outcome == "missing"


def test_an_expired_lease_requeues_the_job_in_its_place(make_store):
    store = make_store()
    _jobs(store, "a", "b")
    assert store.claim("c1", 30, 2.0).id == "a"
    assert store.expire_leases(3.0, max_attempts=3) == [], "the lease still runs"
    assert store.renew("a", "c1", 1, -1.0) == "held"  # its last renewal ends in the past: it ran out
    expired = store.expire_leases(3.0, max_attempts=3)
    assert [(e.id, e.state, e.attempts, e.coordinator) for e in expired] == [("a", "queued", 1, "c1")]
    assert store.ids_in_state("queued") == ["a", "b"], "re-queued in its place"
    assert store.renew("a", "c1", 1, 30) == "lost", "the dead coordinator's lease is gone"
    other = make_store()  # another process's handle (PostgreSQL), the same one (SQLite)
    again = other.claim("c2", 30, 4.0)
    assert again.id == "a" and again.attempts == 2 and again.coordinator == "c2"
    assert not store.finish("a", Ending("succeeded"), 5.0, coordinator="c1", attempt=1), (
        "a zombie cannot finish it"
    )
    assert other.finish("a", Ending("succeeded"), 5.0, coordinator="c2", attempt=2)


def test_a_job_is_failed_after_max_attempts_and_cancel_wins_over_requeue(store):
    _jobs(store, "a", "b")
    for attempt in (1, 2):
        assert store.claim("c1", -1.0, 2.0).id == "a"  # a lease that has run out already
        assert [e.state for e in store.expire_leases(3.0, max_attempts=2)] == (
            ["queued"] if attempt == 1 else ["failed"]
        )
    rec = store.get("a")
    assert (
        rec.state == "failed"
        and rec.attempts == 2
        and "2 attempt" in rec.reason
        and "coordinator" in rec.reason
    )
    assert store.claim("c1", -1.0, 4.0).id == "b"
    store.cancel("b", 4.0)
    assert [(e.id, e.state) for e in store.expire_leases(5.0, max_attempts=3)] == [("b", "cancelled")]


def test_release_gives_the_job_back_in_its_place(store):
    _jobs(store, "a", "b")
    job = store.claim("c1", 30, 2.0)
    assert not store.release("a", "c2", job.attempts), "only its coordinator releases it"
    assert store.release("a", "c1", job.attempts)
    assert store.ids_in_state("queued") == ["a", "b"] and store.get("a").attempts == 1
    assert store.claim("c2", 30, 3.0).attempts == 2


def test_concurrent_claims_never_share_a_job(make_store):
    seed = make_store()
    _jobs(seed, *[f"j{i:02d}" for i in range(40)])
    stores = [make_store() for _ in range(3)]
    taken: list[str] = []
    lock = threading.Lock()

    def coordinator(n: int) -> None:
        store = stores[n % len(stores)]
        while (job := store.claim(f"c{n}", 30, 2.0)) is not None:
            with lock:
                taken.append(job.id)

    threads = [threading.Thread(target=coordinator, args=(n,)) for n in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert sorted(taken) == [f"j{i:02d}" for i in range(40)], "each job claimed exactly once"


def test_recover_requeues_or_interrupts(store):
    _jobs(store, "a", "b", "c")
    store.mark_running("b", 2.0)
    assert store.recover("requeue", 3.0) == ["b"]
    assert store.ids_in_state("queued") == ["a", "b", "c"], "re-queued in its place"
    store.mark_running("a", 4.0)
    assert store.recover("interrupt", 5.0) == ["a"]
    assert store.get("a").state == "failed" and store.get("a").reason == INTERRUPTED_REASON
    store.mark_running("b", 6.0)  # its second start
    assert store.recover("requeue", 7.0, max_attempts=2) == ["b"]
    assert store.get("b").state == "failed" and "2 attempt" in store.get("b").reason


def test_progress_is_stored_as_browser_safe_json(store):
    import math

    _jobs(store, "a")
    store.mark_running("a", 2.0)
    store.save_progress(
        "a", {"best_cost": math.inf, "nested": {"x": math.nan}, "obj": object.__new__(object)}
    )
    p = store.get("a").progress
    assert p["best_cost"] is None and p["nested"]["x"] is None and isinstance(p["obj"], str)


def test_coordinator_heartbeats(store):
    info = CoordinatorInfo(
        id="c1",
        host="h",
        pid=42,
        started_at=1.0,
        max_running=2,
        running=["a"],
        workers=[{"id": "w1", "alive": True}],
    )
    store.heartbeat(info)
    store.heartbeat(CoordinatorInfo(id="c2", host="h2", pid=43, started_at=2.0, max_running=1))
    seen = store.coordinators(max_age_s=10)
    assert (
        [c.id for c in seen] == ["c1", "c2"] and seen[0].running == ["a"] and seen[0].workers[0]["id"] == "w1"
    )
    assert 0 <= seen[0].age_s < 5
    info.running = []
    store.heartbeat(info)
    assert store.coordinators(10)[0].running == []
    # a window that ends before the last heartbeats (the store's clock cannot be advanced): silent
    # coordinators drop out
    assert store.coordinators(max_age_s=-1.0) == [], "silent coordinators drop out"
    store.remove_coordinator("c1")
    assert [c.id for c in store.coordinators(10)] == ["c2"]


def test_signals_reach_other_handles(make_store):
    sender, listener = make_store(), make_store()
    got: dict[str, list] = {"jobs": [], "cancel": [], "events": []}
    both_events = threading.Event()

    def on_event(payload: dict) -> None:
        got["events"].append(payload)
        if len(got["events"]) >= 2:
            both_events.set()

    listener.notifier.subscribe("jobs", got["jobs"].append)
    listener.notifier.subscribe("cancel", got["cancel"].append)
    listener.notifier.subscribe("events", on_event)
    sender.create("a", {}, 1.0)
    sender.claim("c1", 30, 2.0)
    sender.cancel("a", 3.0)
    sender.notifier.event("a", "progress", {"iterations": 3})
    sender.notifier.event("a", "progress", {"big": "x" * 10_000})  # over NOTIFY's limit: sent without data
    assert both_events.wait(30), got  # signals go in order: the jobs and cancel ones came before
    assert got["jobs"] == [{"job": "a"}] and got["cancel"] == [{"job": "a"}]
    assert got["events"][0] == {"job": "a", "kind": "progress", "data": {"iterations": 3}}
    assert got["events"][1]["job"] == "a" and (
        got["events"][1].get("truncated") or "data" in got["events"][1]
    )


# -- schema versions ---------------------------------------------------------------------------------------


def test_sqlite_file_of_the_first_release_is_upgraded(tmp_path):
    path = tmp_path / "jobs.sqlite3"
    db = sqlite3.connect(path)
    for statement in migrations.steps("sqlite")[1]:
        db.execute(statement)
    db.execute("INSERT INTO jobs (id, state, spec, created_at) VALUES ('old', 'succeeded', '{}', 1.0)")
    db.execute("PRAGMA user_version=1")
    db.commit()
    db.close()
    store = SqliteJobStore(path)
    assert store.schema_version() == migrations.LATEST
    old = store.get("old")
    assert old.state == "succeeded" and old.recording is None and not old.cancel_requested
    store.close()


def test_sqlite_file_of_a_newer_release_is_refused(tmp_path):
    path = tmp_path / "jobs.sqlite3"
    SqliteJobStore(path).close()
    db = sqlite3.connect(path)
    db.execute(f"PRAGMA user_version={migrations.LATEST + 1}")
    db.commit()
    db.close()
    with pytest.raises(migrations.SchemaError, match="newer etamp"):
        SqliteJobStore(path)
    db = sqlite3.connect(path)
    db.execute(f"PRAGMA user_version={migrations.LATEST}")
    db.commit()
    db.close()
    SqliteJobStore(path).close()


def test_postgres_schema_is_migrated_explicitly(pg_empty_url):
    from services.jobs.store_postgres import migrate

    with pytest.raises(migrations.SchemaError, match=r"no etamp tables.*etamp db migrate"):
        open_store(pg_empty_url)
    assert migrate(pg_empty_url, target=1) == (0, 1)
    import psycopg

    with psycopg.connect(pg_empty_url, autocommit=True) as conn:
        conn.execute("INSERT INTO jobs (id, state, spec, created_at) VALUES ('old', 'queued', '{}', 1.0)")
    with pytest.raises(migrations.SchemaError, match=r"schema version 1.*etamp db migrate"):
        open_store(pg_empty_url)
    assert migrate(pg_empty_url) == (1, migrations.LATEST)
    assert migrate(pg_empty_url) == (migrations.LATEST, migrations.LATEST), "migrating twice changes nothing"
    store = open_store(pg_empty_url)
    assert store.claim("c1", 30, 2.0).id == "old", "the old queue survives the upgrade"
    store.close()
    with psycopg.connect(pg_empty_url, autocommit=True) as conn:
        conn.execute(
            "INSERT INTO etamp_schema (version, etamp_version) VALUES (%s, 'future')",
            (migrations.LATEST + 1,),
        )
    with pytest.raises(migrations.SchemaError, match="newer etamp"):
        open_store(pg_empty_url)
    with pytest.raises(migrations.SchemaError, match="newer etamp"):
        migrate(pg_empty_url)


def test_postgres_store_and_signals_survive_a_database_restart(pg_cluster, pg_url):
    store = open_store(pg_url)
    got: list = []
    store.notifier.subscribe("events", got.append)
    store.create("a", {}, 1.0)
    pg_cluster.restart()
    from services.jobs.store import StoreUnavailable

    def retry(call):
        def attempt():
            try:
                return (call(),)
            except StoreUnavailable:
                return None

        return wait_for(attempt, 60, "the store to come back", interval=0.2)[0]

    assert retry(lambda: store.get("a")).state == "queued", "committed before the restart: kept"
    retry(lambda: store.create("b", {}, 2.0))

    def heard() -> bool:  # the listener reconnects by itself; an event sent before that is not heard
        store.notifier.event("b", "progress", {"i": 1})
        return bool(got)

    wait_for(heard, 60, "an event through the reconnected listener", interval=0.3)
    assert got[0]["job"] == "b"
    store.close()


def test_progress_history_per_run(make_store):
    store = make_store()
    a = [store.append_progress("j1", 1, {"elapsed_s": float(i), "iterations": i}) for i in range(3)]
    b = store.append_progress("j1", 2, {"elapsed_s": 0.1, "iterations": 1})  # re-queued: a new run
    store.append_progress("j2", 1, {"elapsed_s": 9.0, "best_cost": None})
    assert a == sorted(a) and b > a[-1], "seq increases store-wide"
    other = make_store()  # a coordinator's samples, read by another process's API
    first = other.progress_history("j1", 1)
    assert [s.seq for s in first] == a and [s.data["iterations"] for s in first] == [0, 1, 2]
    assert first[1].elapsed_s == 1.0 and first[1].attempt == 1 and "elapsed_s" not in first[1].data
    assert [s.seq for s in other.progress_history("j1", 2)] == [b]
    assert [s.seq for s in other.progress_history("j1", 1, after=a[0], limit=1)] == [a[1]]
    assert other.progress_history("j2", 1)[0].data == {"best_cost": None}


def test_sqlite_file_with_the_progress_history_only_is_upgraded(tmp_path):
    """Version 2 (the progress history, before coordinators): its samples stay, the lease columns come."""
    path = tmp_path / "jobs.sqlite3"
    db = sqlite3.connect(path)
    for version in (1, 2):
        for statement in migrations.steps("sqlite")[version]:
            db.execute(statement)
    db.execute("INSERT INTO jobs (id, state, spec, created_at) VALUES ('old', 'queued', '{}', 1.0)")
    db.execute("INSERT INTO progress_samples (job_id, attempt, elapsed_s, data) VALUES ('old', 1, 0.5, '{}')")
    db.execute("PRAGMA user_version=2")
    db.commit()
    db.close()
    store = SqliteJobStore(path)
    assert store.schema_version() == migrations.LATEST
    assert len(store.progress_history("old", 1)) == 1
    assert store.claim("c1", 30, 2.0).id == "old"
    store.close()
