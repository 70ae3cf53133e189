"""A router outage shorter than the workers' ``--router-grace``: the evaluations held or waiting during it
wait and are sent again when the workers are back; none fails (issue 24)."""

from __future__ import annotations

import time

import pytest

from services.bus.config import free_port
from services.bus.pool import connected_pool
from services.planner.evaluation import EvalRequest
from tests.e2e.bus_support import SLEEP_SCENE, processes, spawn, wait_until, worker_args

pytestmark = pytest.mark.timeout(240)
DEP = "t-outage"
# Longer than the 10 s the pool used to wait for workers before failing everything, much shorter than the
# workers' --router-grace: the length of the fault is the scenario, the assertions wait for conditions.
OUTAGE_S = 12.0


def test_an_outage_shorter_than_the_router_grace_fails_no_evaluation() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with processes() as procs:
        router = spawn(["router", "--listen", endpoint])
        procs.append(router)
        workers = [
            spawn([*worker_args(endpoint, DEP, f"w{i}", mode="client"), "--router-grace", "120"])
            for i in range(2)
        ]
        procs += workers
        with connected_pool([endpoint], DEP, wait_for=2, wait_s=60) as pool:
            job = pool.bind_job("job-outage", SLEEP_SCENE)
            futures = [job.submit(EvalRequest("sleep", (50,), None, seed=i)) for i in range(80)]
            wait_until(lambda: pool.stats()["completed"] >= 4, 60, "the first evaluations")
            router.kill()
            router.wait(10)
            wait_until(
                lambda: not any(w["alive"] for w in pool.workers()), 30, "the pool to see its workers gone"
            )
            assert pool.stats()["completed"] < len(futures), "the outage must hit evaluations still to do"
            time.sleep(OUTAGE_S)
            procs.append(spawn(["router", "--listen", endpoint]))
            results = [f.result(timeout=120) for f in futures]
            assert all(r.ok for r in results)
            assert pool.stats()["failed"] == 0
        assert all(w.poll() is None for w in workers), "the workers rode out the outage"
