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
    assert package["parameters"]["properties"]["package"]["enum"] == ["examples.blocks1d", "examples.kitchen"]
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
