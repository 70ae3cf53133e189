"""The job service with the real coordinator: SymK, PW-UCT search, two pybullet workers over Zenoh."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from domains.plan_file import PlanFile
from services.coordinator.pipeline_runner import make_runner
from services.recording.readback import read_recording
from tests.api.server_support import read_events, submit, wait_state
from tests.validator.validate_support import assert_valid

pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def real_runner() -> Iterator[object]:
    runner = make_runner(workers=2, deployment="t-api-real")
    yield runner
    runner.close()


@pytest.fixture
def runner(real_runner: object) -> object:  # overrides the scripted stand-in of conftest.py
    return real_runner


def test_submit_follow_and_validate(service, tmp_path: Path) -> None:
    job_id = submit(service.client, task={"family": "transport", "bodies": 2, "seed": 2}, k=50, budget_s=90)
    events = read_events(service.url, job_id, timeout=120)
    kinds = [k for k, _ in events]
    assert "progress" in kinds
    final = events[-1][1]
    assert final["state"] == "succeeded", final
    # the skeleton stage may be over before the stream opens; the search's reports must be there
    searched = [d for k, d in events if k == "progress" and d.get("phase") == "search"]
    assert searched and searched[-1]["tree_nodes"] > 0 and searched[-1]["evaluations"] > 0
    plan = service.client.get(f"/jobs/{job_id}/plan")
    assert plan.status_code == 200
    assert_valid(PlanFile.model_validate(plan.json()))
    rrd = service.client.get(f"/jobs/{job_id}/recording")
    assert rrd.status_code == 200
    path = tmp_path / "job.rrd"
    path.write_bytes(rrd.content)
    content = read_recording(path)
    assert content.complete
    job = service.client.get(f"/jobs/{job_id}").json()
    nodes = content.latest("search/tree", "GraphNodes:node_ids")
    assert len(nodes) == job["progress"]["tree_nodes"]


def test_cancel_a_running_job_leaves_a_readable_recording(service, tmp_path: Path) -> None:
    job_id = submit(
        service.client, task={"family": "cook", "bodies": 3, "seed": 1}, k=50, budget_s=200, stop="budget"
    )
    wait_state(service.client, job_id, "running", timeout=30)
    # wait until the search runs, so that the cancel stops the tree search itself
    deadline = time.monotonic() + 60
    while service.client.get(f"/jobs/{job_id}").json()["progress"].get("phase") != "search":
        assert time.monotonic() < deadline, "the job never reached the search"
        time.sleep(0.05)
    assert service.client.post(f"/jobs/{job_id}/cancel", json={}).status_code in (200, 202)
    job = wait_state(service.client, job_id, "cancelled", timeout=60)
    assert job["state"] == "cancelled"
    rrd = service.client.get(f"/jobs/{job_id}/recording")
    assert rrd.status_code == 200
    path = tmp_path / "cancelled.rrd"
    path.write_bytes(rrd.content)
    content = read_recording(path)
    assert content.complete and any(e.startswith("world/") for e in content.entities)


def test_workers_lists_the_pool(service) -> None:
    body = httpx.get(f"{service.url}/workers", timeout=10).json()
    assert body["count"] == 2
    assert all(w["alive"] for w in body["workers"])


def test_a_domain_package_job_plans_through_the_workers(service) -> None:
    # examples.blocks1d is registered under the etamp.domains entry points: allowed, and served by the workers
    from domains.package_replay import replay

    example = Path(__file__).resolve().parents[2] / "examples" / "blocks1d" / "problems"
    import json

    task = {
        "family": "package",
        "package": "examples.blocks1d",
        "problem": (example / "blocked.pddl").read_text(),
        "values": json.loads((example / "blocked.json").read_text()),
    }
    tasks = service.client.get("/tasks").json()
    package = next(f for f in tasks["families"] if f["family"] == "package")
    assert package["parameters"]["properties"]["package"]["enum"] == [
        "examples.blocks1d",
        "examples.kitchen",
        "examples.sorting2d",
    ]
    assert package["example"]["problem"] == task["problem"]
    job_id = submit(service.client, task=task, budget_s=60)
    final = wait_state(service.client, job_id, {"succeeded", "failed"}, timeout=90)
    assert final["state"] == "succeeded", final
    plan = service.client.get(f"/jobs/{job_id}/plan").json()
    assert [a["symbols"][0] for a in plan["actions"] if a["name"] == "pick"] == ["b", "a"]
    assert replay(plan) == []
    rejected = service.client.post("/jobs", json={"task": {**task, "package": "examples.other"}})
    assert rejected.status_code == 422
    assert rejected.json()["detail"][0]["loc"] == ["body", "task", "package", "package"]
    bad = service.client.post("/jobs", json={"task": {**task, "values": {"zz": 1}}})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "task", "package", "values"]


def test_a_python_problem_of_a_pddlstream_style_package_through_the_job_api(service) -> None:
    # examples.sorting2d: numpy streams in PDDLStream's wrappers, its problem named from PROBLEMS (Python
    # (init, goal)), an optimistic value for its cost function; planned by the workers, replayed in its world
    from domains.package_replay import replay

    task = {"family": "package", "package": "examples.sorting2d", "problem_name": "crowded", "seed": 0}
    job_id = submit(service.client, task=task, budget_s=60, optimistic_values={"Distance": 1.0})
    final = wait_state(service.client, job_id, {"succeeded", "failed"}, timeout=90)
    assert final["state"] == "succeeded", final
    plan = service.client.get(f"/jobs/{job_id}/plan").json()
    assert [a["symbols"][0] for a in plan["actions"] if a["name"] == "lift"] == ["p2", "p1"]
    assert replay(plan) == []
    bad = service.client.post("/jobs", json={"task": task, "optimistic_values": {"speed": 1}})
    assert bad.status_code == 422, bad.text
    assert bad.json()["detail"][0]["loc"] == ["body", "optimistic_values"]
    assert "'speed': the task declares no such function" in bad.json()["detail"][0]["msg"]
    both = service.client.post("/jobs", json={"task": {**task, "problem": "(define (problem p))"}})
    assert both.status_code == 422 and "either problem" in both.text
    unknown = service.client.post("/jobs", json={"task": {**task, "problem_name": "nope"}})
    assert unknown.status_code == 422
    assert unknown.json()["detail"][0]["loc"] == ["body", "task", "package", "problem_name"]
    family = service.client.post(
        "/jobs", json={"task": {"family": "transport", "bodies": 1}, "optimistic_values": {"dist": 1}}
    )
    assert family.status_code == 422 and family.json()["detail"][0]["loc"] == ["body", "optimistic_values"]


def test_the_pybullet_kitchen_package_through_the_job_api(service) -> None:
    import json

    from domains.package_replay import replay

    kitchen = Path(__file__).resolve().parents[2] / "examples" / "kitchen" / "problems"
    task = {
        "family": "package",
        "package": "examples.kitchen",
        "problem": (kitchen / "cook2.pddl").read_text(),
        "values": json.loads((kitchen / "cook2.json").read_text()),
    }
    job_id = submit(service.client, task=task, budget_s=120)
    final = wait_state(service.client, job_id, {"succeeded", "failed"}, timeout=150)
    assert final["state"] == "succeeded", final
    assert replay(service.client.get(f"/jobs/{job_id}/plan").json()) == []
