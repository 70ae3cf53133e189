"""The job life cycle over real HTTP: submit, follow, inspect, fetch plan and recording, list, cancel."""

from __future__ import annotations

import threading
import time

import httpx

from api.app import create_app
from api.settings import Settings
from tests.api.runner_support import ScriptedRunner, recording_bytes
from tests.api.server_support import read_events, start_service, submit, wait_state


def test_submit_follow_events_to_the_final_state(service):
    resp = service.client.post(
        "/jobs", json={"task": {"family": "transport", "bodies": 2, "seed": 3}, "seed": 4}
    )
    assert resp.status_code == 202
    job_id = resp.json()["id"]
    assert resp.headers["location"] == f"/jobs/{job_id}"

    events = read_events(service.url, job_id)
    kinds = [k for k, _ in events]
    assert kinds[0] in ("snapshot", "end")
    assert kinds[-1] == "end" and kinds.count("end") == 1
    final = events[-1][1]
    assert final["state"] == "succeeded"
    assert final["id"] == job_id

    job = service.client.get(f"/jobs/{job_id}").json()
    assert job["state"] == "succeeded"
    assert job["spec"]["task"] == {"family": "transport", "bodies": 2, "seed": 3}
    assert job["spec"]["seed"] == 4
    assert job["created_at"] <= job["started_at"] <= job["finished_at"]
    assert job["elapsed_s"] >= 0
    p = job["progress"]
    assert (
        p["phase"] == "search" and p["iterations"] == 4 and p["tree_nodes"] == 12 and p["evaluations"] == 28
    )
    assert p["skeletons_tried"] == 4 and p["best_cost"] == 14.0
    assert p["custom_metric"] == 16, "unknown progress keys are passed through"
    assert job["result"] == {"cost": 14.0, "actions": 3}

    plan = service.client.get(f"/jobs/{job_id}/plan")
    assert plan.status_code == 200
    assert plan.json()["task"]["seed"] == 3 and len(plan.json()["actions"]) == 3

    rec = service.client.get(job["links"]["recording"])
    assert rec.status_code == 200
    assert rec.headers["content-type"] == "application/octet-stream"
    assert rec.content == recording_bytes(job_id)
    assert (service.settings.recordings_path / f"{job_id}.rrd").is_file()


def test_progress_events_arrive_while_running(make_service):
    runner = ScriptedRunner(steps=6, step_s=0.05)
    live = make_service(runner)
    job_id = submit(live.client)
    events = read_events(live.url, job_id)
    progress = [d for k, d in events if k == "progress"]
    assert len(progress) >= 3
    iterations = [d["iterations"] for d in progress if "iterations" in d]
    assert iterations == sorted(iterations)
    assert events[-1][1]["progress"]["iterations"] == 6


def test_events_after_the_end_give_the_final_event_at_once(service):
    job_id = submit(service.client)
    wait_state(service.client, job_id, "succeeded")
    events = read_events(service.url, job_id, timeout=5)
    assert [k for k, _ in events] == ["end"]
    assert events[0][1]["state"] == "succeeded"


def test_cancel_a_running_job(make_service):
    runner = ScriptedRunner(steps=2, step_s=0.01)
    runner.hold = threading.Event()  # jobs stay running until released
    live = make_service(runner)
    job_id = submit(live.client)
    wait_state(live.client, job_id, "running")

    resp = live.client.post(f"/jobs/{job_id}/cancel", json={})
    assert resp.status_code == 200
    assert resp.json()["state"] in ("running", "cancelled")
    job = wait_state(live.client, job_id, "cancelled")
    assert job["reason"] == "cancelled by request"
    assert runner.cancelled == [job_id], "the runner saw its cancel event"
    assert live.client.get(f"/jobs/{job_id}/plan").status_code == 409
    assert read_events(live.url, job_id, timeout=5)[-1][1]["state"] == "cancelled"


def test_a_cancelled_queued_job_never_starts(make_service):
    runner = ScriptedRunner(steps=1, step_s=0.01)
    runner.hold = threading.Event()
    live = make_service(runner, max_running=1)
    first = submit(live.client)
    wait_state(live.client, first, "running")
    second = submit(live.client)
    assert live.client.get(f"/jobs/{second}").json()["state"] == "queued"

    resp = live.client.post(f"/jobs/{second}/cancel", json={})
    assert resp.status_code == 200 and resp.json()["state"] == "cancelled"
    runner.hold.set()
    wait_state(live.client, first, "succeeded")
    assert second not in runner.started
    assert live.client.get(f"/jobs/{second}").json()["state"] == "cancelled"


def test_cancel_a_finished_job_is_409(service):
    job_id = submit(service.client)
    wait_state(service.client, job_id, "succeeded")
    resp = service.client.post(f"/jobs/{job_id}/cancel", json={})
    assert resp.status_code == 409
    assert "already succeeded" in resp.json()["detail"]


def test_a_runner_that_raises_fails_the_job_with_its_message(make_service):
    live = make_service(ScriptedRunner(raise_seeds=frozenset({13}), fail_seeds=frozenset({14})))
    raised = submit(live.client, seed=13)
    failed = submit(live.client, seed=14)
    ok = submit(live.client, seed=15)
    job = wait_state(live.client, raised, "failed")
    assert job["reason"] == "scripted failure for seed 13"
    job = wait_state(live.client, failed, "failed")
    assert job["reason"] == "no skeleton reached the goal; raise k or the budget"
    plan = live.client.get(f"/jobs/{failed}/plan")
    assert plan.status_code == 409 and "raise k or the budget" in plan.json()["detail"]
    assert wait_state(live.client, ok, "succeeded")["state"] == "succeeded", (
        "the slot survives a raising runner"
    )


def test_plan_is_404_until_it_exists(make_service):
    runner = ScriptedRunner(steps=1)
    runner.hold = threading.Event()
    live = make_service(runner)
    job_id = submit(live.client)
    resp = live.client.get(f"/jobs/{job_id}/plan")
    assert resp.status_code == 404 and "no plan yet" in resp.json()["detail"]
    assert live.client.get(f"/jobs/{job_id}/recording").status_code == 404
    runner.hold.set()
    wait_state(live.client, job_id, "succeeded")
    assert live.client.get(f"/jobs/{job_id}/plan").status_code == 200


def test_list_jobs_pages_and_filters(make_service):
    live = make_service(ScriptedRunner(steps=1, fail_seeds=frozenset({1})))
    ids = [submit(live.client, seed=i % 2) for i in range(5)]  # seeds 0,1,0,1,0: 2 fail
    for job_id in ids:
        wait_state(live.client, job_id, {"succeeded", "failed"})

    seen, cursor = [], None
    while True:
        params = {"limit": 2, **({"cursor": cursor} if cursor else {})}
        page = live.client.get("/jobs", params=params).json()
        assert page["total"] == 5
        seen += [j["id"] for j in page["items"]]
        cursor = page["next_cursor"]
        if cursor is None:
            break
    assert seen == ids[::-1], "newest first, each job once"

    page = live.client.get("/jobs", params={"limit": 2, "offset": 4}).json()
    assert [j["id"] for j in page["items"]] == [ids[0]] and page["next_cursor"] is None
    failed = live.client.get("/jobs", params={"state": "failed"}).json()
    assert failed["total"] == 2 and {j["id"] for j in failed["items"]} == {ids[1], ids[3]}
    both = live.client.get("/jobs", params=[("state", "failed"), ("state", "succeeded")]).json()
    assert both["total"] == 5


def test_twenty_concurrent_submissions_all_end(make_service):
    runner = ScriptedRunner(steps=3, step_s=0.01)
    live = make_service(runner, max_running=2)
    ids: list[str] = []
    lock = threading.Lock()

    def one(i: int) -> None:
        with httpx.Client(base_url=live.url, timeout=10) as c:
            job_id = submit(c, seed=i)
        with lock:
            ids.append(job_id)

    threads = [threading.Thread(target=one, args=(i,)) for i in range(20)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert len(ids) == 20 and len(set(ids)) == 20
    for job_id in ids:
        assert (
            wait_state(live.client, job_id, {"succeeded", "failed", "cancelled"}, timeout=60)["state"]
            == "succeeded"
        )
    assert runner.max_seen_running <= 2
    assert sorted(runner.started) == sorted(ids)
    health = live.client.get("/health").json()
    assert health["jobs"]["succeeded"] == 20 and health["queued"] == 0 and health["running"] == 0


def test_one_slot_runs_jobs_in_submission_order(make_service):
    runner = ScriptedRunner(steps=1, step_s=0.005)
    runner.hold = threading.Event()
    live = make_service(runner, max_running=1)
    ids = [submit(live.client, seed=i) for i in range(6)]
    runner.hold.set()
    for job_id in ids:
        wait_state(live.client, job_id, "succeeded")
    assert runner.started == ids


def test_tasks_workers_health_docs(service):
    tasks = service.client.get("/tasks").json()
    families = {f["family"]: f for f in tasks["families"]}
    assert set(families) == {"transport", "cook", "regrasp", "custom", "package"}  # package: the examples
    assert families["transport"]["parameters"]["properties"]["bodies"]["maximum"] == 6
    assert tasks["scene_schema"]  # domains.scene's model, or the fallback
    assert tasks["limits"]["k"] == {"min": 1, "max": 1000}
    workers = service.client.get("/workers").json()
    assert workers["count"] == 1 and workers["workers"][0]["id"] == "scripted-0"
    health = service.client.get("/health").json()
    assert health["status"] == "ok" and health["max_running"] == 1
    assert service.client.get("/docs").status_code == 200
    schema = service.client.get("/openapi.json").json()
    assert schema["components"]["schemas"]["TransportTask"]["required"] == ["family"]


def test_a_client_that_leaves_the_event_stream_is_unsubscribed(make_service):
    runner = ScriptedRunner(steps=1)
    runner.hold = threading.Event()
    live = make_service(runner)
    job_id = submit(live.client)
    hub = live.server.config.app.state.service.hub
    with httpx.Client(base_url=live.url, timeout=10) as c, c.stream("GET", f"/jobs/{job_id}/events") as resp:
        lines = resp.iter_lines()  # keep a reference: a dropped iterator closes the response
        assert next(lines) == "event: snapshot"
        assert hub.subscribers(job_id) == 1
    deadline = time.monotonic() + 10
    while hub.subscribers(job_id):
        assert time.monotonic() < deadline, "the subscription outlived its client"
        time.sleep(0.02)
    runner.hold.set()
    wait_state(live.client, job_id, "succeeded")


def test_an_unexpected_error_is_a_json_500_with_an_id(runner, data_dir, caplog):
    settings = Settings.load({}, data_dir=data_dir)
    app = create_app(settings, runner)

    @app.get("/boom")
    def boom() -> None:
        raise RuntimeError("a bug")

    live = start_service(settings, runner, app)
    try:
        resp = live.client.get("/boom")
        assert resp.status_code == 500
        body = resp.json()
        assert body["error_id"] in body["detail"]
        assert any(body["error_id"] in r.getMessage() for r in caplog.records)
    finally:
        live.stop()


class _NoPool(ScriptedRunner):
    def workers(self):
        raise ConnectionError("router unreachable")


def test_workers_unavailable_is_503(make_service):
    live = make_service(_NoPool())
    resp = live.client.get("/workers")
    assert resp.status_code == 503 and "router unreachable" in resp.json()["detail"]
