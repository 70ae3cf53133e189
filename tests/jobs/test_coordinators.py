"""Several processes on one PostgreSQL store: HTTP-only API replicas (``etamp serve --coordinators 0``) and
``etamp coordinator`` processes, all real processes on a private cluster. The coordinators run the scripted
runner (tests.api.runner_support), which logs each run it starts with its pid: the queue, the leases, the
cancels and the events are what is under test here; tests/e2e/test_coordinators_planner.py runs the planner.
"""

from __future__ import annotations

import collections
import json
import signal
import subprocess
import sys
import textwrap
import threading
import time

import httpx
import pytest

from tests.api.process_support import Procs, run_log, wait_for
from tests.api.server_support import submit

pytestmark = pytest.mark.timeout(180)


@pytest.fixture
def procs(tmp_path, pg_url):
    p = Procs(tmp_path, pg_url, env={"ETAMP_TEST_RUN_LOG": str(tmp_path / "runs.log")})
    yield p
    p.close()


def _job(url: str, job_id: str) -> dict:
    return httpx.get(f"{url}/jobs/{job_id}", timeout=10).json()


def _heartbeats(url: str, coordinator: str, n: int) -> None:
    """Until ``n`` heartbeats of ``coordinator`` were seen through the API (its ``last_seen_s`` grows
    between two and drops at each)."""
    beats, last = 0, float("inf")

    def beat() -> bool:
        nonlocal beats, last
        listed = httpx.get(f"{url}/coordinators", timeout=10).json()["coordinators"]
        for c in listed:
            if c["id"] == coordinator:
                beats += c["last_seen_s"] < last
                last = c["last_seen_s"]
        return beats >= n

    wait_for(beat, 60, f"{n} heartbeats of {coordinator}", interval=0.1)


def _all_finished(url: str, ids: list[str]):
    jobs = [_job(url, j) for j in ids]
    return jobs if all(j["state"] in ("succeeded", "failed", "cancelled") for j in jobs) else None


def _events(url: str, job_id: str, out: list, timeout: float = 60) -> threading.Thread:
    """Read a job's server-sent events into ``out`` (kind, data) on a thread, until the stream ends."""

    def read() -> None:
        kind = None
        with httpx.stream("GET", f"{url}/jobs/{job_id}/events", timeout=timeout) as resp:
            for line in resp.iter_lines():
                if line.startswith("event:"):
                    kind = line.split(":", 1)[1].strip()
                elif line.startswith("data:") and kind:
                    out.append((kind, json.loads(line.split(":", 1)[1])))

    t = threading.Thread(target=read, daemon=True)
    t.start()
    return t


def test_two_coordinators_share_20_jobs_and_each_runs_once(procs, tmp_path):
    env = {"ETAMP_TEST_STEPS": "5", "ETAMP_TEST_STEP_S": "0.03"}
    a, b = procs.coordinator("ca", env=env), procs.coordinator("cb", env=env)
    api = procs.api()
    with httpx.Client(base_url=api.url, timeout=10) as client:
        ids = [submit(client, seed=i) for i in range(20)]
        jobs = wait_for(lambda: _all_finished(api.url, ids), 120, "20 jobs to finish")
        assert [j["state"] for j in jobs] == ["succeeded"] * 20
        assert all(j["attempts"] == 1 for j in jobs), "no job started twice"
        runs = run_log(tmp_path / "runs.log")
        assert sorted(job for _, job in runs) == sorted(ids), "each job ran exactly once"
        by_pid = collections.Counter(pid for pid, _ in runs)
        assert set(by_pid) == {a.popen.pid, b.popen.pid}, f"both coordinators took jobs: {by_pid}"
        assert {j["coordinator"] for j in jobs} == {"ca", "cb"}
        coordinators = client.get("/coordinators").json()
        assert sorted(c["id"] for c in coordinators["coordinators"]) == ["ca", "cb"]
        health = client.get("/health/ready").json()
        assert (
            health["status"] == "ok" and health["coordinators_live"] == 2 and health["store"] == "postgresql"
        )
        assert health["max_running"] == 2 and health["jobs"]["succeeded"] == 20
        assert client.get("/workers").json()["count"] == 1, "the scripted worker, listed once for both"
        plan = client.get(f"/jobs/{ids[0]}/plan")
        assert plan.status_code == 200 and plan.json()["actions"]
        rec = client.get(f"/jobs/{ids[0]}/recording")
        assert rec.status_code == 200 and rec.content.startswith(
            b"scripted recording of " + ids[0].encode()
        ), "the API serves the recording a coordinator wrote to the shared directory"


def test_a_killed_coordinators_job_is_rerun_by_another_after_its_lease(procs, tmp_path):
    # c1's run goes on until it is killed; c2's re-run takes a moment. The lease is long enough that a
    # loaded machine's scheduling delays never let it lapse while c1 lives (it renews every 2 s).
    first = procs.coordinator("c1", env={"ETAMP_TEST_STEPS": "100000", "ETAMP_TEST_STEP_S": "0.05"})
    api = procs.api()
    with httpx.Client(base_url=api.url, timeout=10) as client:
        job_id = submit(client)
        wait_for(
            lambda: _job(api.url, job_id).get("progress", {}).get("iterations"), 30, "the job to progress"
        )
        assert _job(api.url, job_id)["coordinator"] == "c1"
        procs.coordinator("c2", env={"ETAMP_TEST_STEPS": "20", "ETAMP_TEST_STEP_S": "0.05"})
        # idle, c2 must not take c1's job while c1 lives: wait until c2 has swept at least once (its sweep
        # follows each heartbeat after the first, so three heartbeats seen means a sweep is done)
        _heartbeats(api.url, "c2", 3)
        assert _job(api.url, job_id)["attempts"] == 1
        first.kill9()  # no shutdown code runs: the lease just stops being renewed
        killed = time.monotonic()
        again = wait_for(
            lambda: (
                (j := _job(api.url, job_id))["attempts"] == 2 and j["state"] in ("running", "succeeded") and j
            ),
            60,
            "the job to run again",
        )
        rerun_after = time.monotonic() - killed
        assert again["coordinator"] == "c2"
        done = wait_for(lambda: _all_finished(api.url, [job_id]), 60, "the re-run to finish")[0]
        assert done["state"] == "succeeded" and done["attempts"] == 2
        assert [job for _, job in run_log(tmp_path / "runs.log")] == [job_id, job_id]
        assert done["links"]["recording"] and client.get(f"/jobs/{job_id}/recording").status_code == 200
        assert rerun_after < 60, rerun_after  # bounded by the wait above; the benchmark measures it


def test_a_cancel_sent_to_one_api_replica_stops_the_job_on_a_coordinator(procs):
    procs.coordinator("c1", env={"ETAMP_TEST_STEPS": "100000", "ETAMP_TEST_STEP_S": "0.02"})
    front, other = procs.api("api1"), procs.api("api2")
    with httpx.Client(base_url=front.url, timeout=10) as client:
        job_id = submit(client)
        wait_for(
            lambda: _job(front.url, job_id).get("progress", {}).get("iterations"), 30, "the job to progress"
        )
        events: list = []
        reader = _events(front.url, job_id, events)
        wait_for(lambda: any(k == "progress" for k, _ in events), 20, "progress events on the first replica")
        resp = httpx.post(f"{other.url}/jobs/{job_id}/cancel", json={}, timeout=10)
        assert resp.status_code == 200 and resp.json()["cancel_requested"] is True
        reader.join(30)
        assert not reader.is_alive(), "the first replica's stream ended"
        kind, final = events[-1]
        assert kind == "end" and final["state"] == "cancelled" and final["reason"] == "cancelled by request"
        job = _job(other.url, job_id)
        assert job["state"] == "cancelled" and job["progress"]["iterations"] < 100000


def test_the_api_restarts_while_jobs_run_and_nothing_is_lost(procs, tmp_path):
    release = tmp_path / "release"  # each job runs its steps, then waits for this file
    env = {"ETAMP_TEST_STEPS": "5", "ETAMP_TEST_STEP_S": "0.02", "ETAMP_TEST_HOLD_FILE": str(release)}
    procs.coordinator("c1", env=env)
    api = procs.api("api")
    with httpx.Client(base_url=api.url, timeout=10) as client:
        ids = [submit(client, seed=i) for i in range(4)]
    wait_for(lambda: _job(api.url, ids[0])["state"] == "running", 20, "the first job to start")
    api.kill9()  # waits for the process to be gone: its port is free
    port = int(api.url.rsplit(":", 1)[1])
    back = procs.api("api-again", port=port)  # the same address, as behind a load balancer
    running = ids[0]
    assert _job(back.url, running)["state"] == "running", "held until the file exists"
    events: list = []
    reader = _events(back.url, running, events)
    wait_for(lambda: any(k == "snapshot" for k, _ in events), 30, "the new replica's event stream")
    release.touch()
    reader.join(60)
    assert events and events[-1][0] == "end" and events[-1][1]["state"] == "succeeded"
    jobs = wait_for(lambda: _all_finished(back.url, ids), 60, "every job to finish")
    assert [j["state"] for j in jobs] == ["succeeded"] * 4 and all(j["attempts"] == 1 for j in jobs)
    assert back.url == api.url


def test_a_stopping_coordinator_gives_its_job_back_at_once(procs):
    # c1's run would go on until stopped; c2's re-run ends after 100 steps
    first = procs.coordinator(
        "c1", env={"ETAMP_TEST_STEPS": "100000", "ETAMP_TEST_STEP_S": "0.05"}, lease_s=60
    )
    env = {"ETAMP_TEST_STEPS": "100", "ETAMP_TEST_STEP_S": "0.05"}
    api = procs.api()
    job_id = submit(httpx.Client(base_url=api.url, timeout=10))
    wait_for(lambda: _job(api.url, job_id).get("progress", {}).get("iterations"), 30, "the job to progress")
    assert first.terminate() == 0, first.output()
    job = _job(api.url, job_id)
    assert job["state"] == "queued" and job["attempts"] == 1, job
    procs.coordinator("c2", env=env, lease_s=60)
    done = wait_for(lambda: _all_finished(api.url, [job_id]), 60, "the job to finish on c2")[0]
    assert done["state"] == "succeeded" and done["attempts"] == 2 and done["coordinator"] == "c2"
    assert "c1" not in [c["id"] for c in httpx.get(f"{api.url}/coordinators").json()["coordinators"]]


def test_an_api_without_coordinators_is_degraded_and_jobs_wait(procs):
    api = procs.api()
    health = httpx.get(f"{api.url}/health/ready", timeout=10)
    assert health.status_code == 503 and "no live coordinator" in " ".join(health.json()["problems"])
    job_id = submit(httpx.Client(base_url=api.url, timeout=10))
    assert _job(api.url, job_id)["state"] == "queued", "no process that could run it exists yet"
    procs.coordinator("late", env={"ETAMP_TEST_STEPS": "2"})
    assert wait_for(lambda: _all_finished(api.url, [job_id]), 30, "the job to run")[0]["state"] == "succeeded"
    assert httpx.get(f"{api.url}/health/ready", timeout=10).status_code == 200


def test_embedded_coordinator_on_postgres_works_beside_external_ones(make_service, procs, pg_url, tmp_path):
    procs.coordinator("ext", env={"ETAMP_TEST_STEPS": "3", "ETAMP_TEST_STEP_S": "0.05"})
    live = make_service(db=pg_url, recordings_dir=procs.recordings, coordinator_id="embedded")
    ids = [submit(live.client, seed=i) for i in range(8)]
    jobs = wait_for(lambda: _all_finished(live.url, ids), 60, "8 jobs to finish")
    assert [j["state"] for j in jobs] == ["succeeded"] * 8
    assert {j["coordinator"] for j in jobs} <= {"ext", "embedded"} and all(j["attempts"] == 1 for j in jobs)
    names = sorted(c["id"] for c in live.client.get("/coordinators").json()["coordinators"])
    assert names == ["embedded", "ext"]


def test_jobs_survive_a_database_restart(procs, pg_cluster):
    procs.coordinator("c1", env={"ETAMP_TEST_STEPS": "60", "ETAMP_TEST_STEP_S": "0.05"}, lease_s=30)
    api = procs.api()
    job_id = submit(httpx.Client(base_url=api.url, timeout=10))
    wait_for(lambda: _job(api.url, job_id).get("progress", {}).get("iterations"), 30, "the job to progress")
    pg_cluster.restart()  # far shorter than the lease, even on a loaded machine: the job goes on
    later = wait_for(lambda: _try_submit(api.url), 30, "the API to take jobs again")
    jobs = wait_for(lambda: _all_finished(api.url, [job_id, later]), 60, "both jobs to finish")
    assert [j["state"] for j in jobs] == ["succeeded", "succeeded"] and jobs[0]["attempts"] == 1


def _try_submit(url: str) -> str | None:
    try:
        resp = httpx.post(f"{url}/jobs", json={"task": {"family": "transport", "bodies": 1}}, timeout=10)
    except httpx.TransportError:
        return None
    return resp.json()["id"] if resp.status_code == 202 else None


def test_sigint_stops_a_coordinator_like_sigterm_and_a_dead_parent_stops_it(procs, tmp_path):
    env = {"ETAMP_TEST_STEPS": "200", "ETAMP_TEST_STEP_S": "0.05"}
    first = procs.coordinator("c1", env=env, lease_s=60)
    api = procs.api()
    job_id = submit(httpx.Client(base_url=api.url, timeout=10))
    wait_for(lambda: _job(api.url, job_id).get("progress", {}).get("iterations"), 30, "the job to progress")
    first.popen.send_signal(signal.SIGINT)
    assert first.popen.wait(20) == 0, first.output()
    assert _job(api.url, job_id)["state"] == "queued", "given back, as on SIGTERM"

    # a parent starts a coordinator with --parent-pid, then dies without a word
    log = tmp_path / "orphan.log"
    script = tmp_path / "parent.py"
    script.write_text(
        textwrap.dedent(f"""
        import os, subprocess, sys, time
        args = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())",
                "coordinator", "--db", {procs.db_url!r}, "--id", "orphan", "--parent-pid", str(os.getpid()),
                "--runner-factory", "tests.api.runner_support:make_runner"]
        child = subprocess.Popen(args, stdout=open({str(log)!r}, "wb"), stderr=subprocess.STDOUT)
        print(child.pid, flush=True)
        time.sleep(120)
    """)
    )
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=procs.env)
    child_pid = int(parent.stdout.readline())
    wait_for(lambda: _job(api.url, job_id)["state"] == "succeeded", 60, "the coordinator to run the job")
    parent.kill()
    parent.wait(10)
    parent.stdout.close()

    def gone() -> bool:
        try:
            with open(f"/proc/{child_pid}/stat") as f:
                return f.read().split()[2] == "Z"  # exited; init reaps it
        except FileNotFoundError:
            return True

    wait_for(gone, 20, "the coordinator to stop after its parent died")
    assert "is gone; stopping" in log.read_text()


def test_the_embedded_service_lists_its_own_coordinator(service):
    listed = service.client.get("/coordinators").json()
    assert listed["count"] == 1 and listed["coordinators"][0]["in_this_process"] is True
    health = service.client.get("/health").json()
    assert health["coordinators_live"] == 1 and health["store"] == "sqlite" and health["max_running"] == 1
    job_id = submit(service.client)
    job = wait_for(
        lambda: (j := service.client.get(f"/jobs/{job_id}").json())["state"] == "succeeded" and j,
        20,
        "the job",
    )
    assert job["coordinator"] == listed["coordinators"][0]["id"]


def _raw_events(url: str, job_id: str, headers: dict | None = None) -> list[tuple[str, str | None, dict]]:
    """(kind, id, data) of each event of a job's stream, until it ends."""
    out: list[tuple[str, str | None, dict]] = []
    fields: dict[str, str] = {}
    with httpx.stream("GET", f"{url}/jobs/{job_id}/events", headers=headers or {}, timeout=60) as resp:
        for line in resp.iter_lines():
            if not line:  # an event ends at a blank line; its fields come in any order
                if "data" in fields:
                    out.append((fields.get("event", "message"), fields.get("id"), json.loads(fields["data"])))
                fields = {}
            elif ":" in line and not line.startswith(":"):
                name, value = line.split(":", 1)
                fields[name] = value.strip()
    return out


def test_the_progress_history_and_event_ids_work_across_processes(procs):
    env = {"ETAMP_TEST_STEPS": "40", "ETAMP_TEST_STEP_S": "0.05", "ETAMP_PROGRESS_INTERVAL_S": "0.1"}
    procs.coordinator("c1", env=env)
    front, other = procs.api("api1"), procs.api("api2")
    job_id = submit(httpx.Client(base_url=front.url, timeout=10))
    events = _raw_events(front.url, job_id)
    assert events[-1][0] == "end" and events[-1][2]["state"] == "succeeded"
    ids = [int(eid) for kind, eid, _ in events if kind == "progress" and eid]
    history = httpx.get(f"{other.url}/jobs/{job_id}/progress", timeout=10).json()
    seqs = [s["seq"] for s in history["samples"]]
    assert len(seqs) >= 3 and history["complete"] and history["samples"][-1]["iterations"] == 40
    assert ids and set(ids) <= set(seqs), "each stored sample's event carries its seq as the SSE id"
    # a client that lost its stream resumes on another replica: the samples it missed, then the end
    resumed = _raw_events(other.url, job_id, headers={"Last-Event-ID": str(seqs[0])})
    assert [int(eid) for kind, eid, _ in resumed if kind == "progress" and eid] == seqs[1:]
    assert resumed[-1][0] == "end"
