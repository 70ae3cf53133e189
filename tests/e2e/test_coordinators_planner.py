"""The distributed deployment with the real planner: PostgreSQL (a private cluster), a Zenoh router, one
worker, two ``etamp coordinator`` processes with the production runner and an HTTP-only API. Jobs are
planned by whichever coordinator claims them; the API serves their plans and complete recordings from the
shared directory, and a plan validates in a fresh world."""

from __future__ import annotations

import time

import httpx
import pytest

from services.bus.config import free_port
from tests.api.process_support import Procs, wait_for
from tests.e2e.bus_support import kill, spawn, worker_args

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def test_two_coordinators_plan_real_jobs_through_one_router(tmp_path, pg_url):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    helpers = [spawn(["router", "--listen", endpoint], tmp_path / "router.log")]
    procs = Procs(tmp_path, pg_url, env={"RERUN_TELEMETRY": "false"})
    try:
        time.sleep(0.5)
        helpers.append(spawn(worker_args(endpoint, "t-coord", "w1", mode="client"), tmp_path / "worker.log"))
        extra = ("--connect", endpoint, "--deployment", "t-coord")
        for name in ("ca", "cb"):
            procs.coordinator(name, lease_s=10, extra=extra, runner=None)
        api = procs.api()
        with httpx.Client(base_url=api.url, timeout=20) as client:
            wait_for(lambda: client.get("/health/ready").status_code == 200, 60, "a live worker")
            body = {"task": {"family": "transport", "bodies": 1, "seed": 0}, "budget_s": 60}
            ids = [client.post("/jobs", json={**body, "seed": s}).json()["id"] for s in (0, 1, 2)]

            def finished():
                jobs = [client.get(f"/jobs/{j}").json() for j in ids]
                return jobs if all(j["state"] in ("succeeded", "failed", "cancelled") for j in jobs) else None

            jobs = wait_for(finished, 240, "three transport-1 jobs", interval=0.2)
            assert [j["state"] for j in jobs] == ["succeeded"] * 3, [j.get("reason") for j in jobs]
            assert {j["coordinator"] for j in jobs} <= {"ca", "cb"} and all(j["attempts"] == 1 for j in jobs)
            for job_id in ids:
                rec = client.get(f"/jobs/{job_id}/recording")
                assert rec.status_code == 200 and rec.headers["x-etamp-complete"] == "true", job_id
                assert rec.content[:4] == b"RRF2", "a Rerun file"
            plan = client.get(f"/jobs/{ids[0]}/plan")
            assert plan.status_code == 200 and plan.json()["actions"]
        from tests.validator.validate_support import assert_valid

        assert_valid(plan.json())  # the independent validator
    finally:
        procs.close()
        kill(helpers)
