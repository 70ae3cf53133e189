"""Whole planning jobs through real worker processes over Zenoh: a plan, a worker killed mid-job, all
workers killed, and workers on two other "hosts" (network namespaces)."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from typing import Any

import pytest

from domains.plan_file import PlanFile
from services.bus.config import free_port
from services.bus.pool import connected_pool
from services.coordinator.local_workers import ETAMP, embedded_pool
from services.coordinator.pipeline import run_pipeline
from services.coordinator.spec import JobOutcome, JobSpec
from tests.e2e.bus_support import REPO, processes, spawn, wait_until, worker_args
from tests.e2e.test_bus_netns import hosts  # noqa: F401  (the fixture)
from tests.validator.validate_support import assert_valid

pytestmark = pytest.mark.timeout(180)


def _spec(family: str, bodies: int, seed: int, budget: float = 90.0, stop: str = "first") -> JobSpec:
    return JobSpec(
        task={"family": family, "bodies": bodies, "seed": seed}, k=50, budget_s=budget, seed=seed, stop=stop
    )


# A first plan can take a dozen evaluations, all answered by whichever worker built its world first; the
# anytime mode keeps several playouts evaluating for the whole budget, so every live worker takes part.
SPREAD = {"budget": 8.0, "stop": "budget"}


def _valid(outcome: JobOutcome) -> None:
    assert outcome.status == "succeeded", outcome.reason
    assert_valid(PlanFile.model_validate(outcome.plan))


def test_a_job_through_two_workers_gives_a_valid_plan() -> None:
    with embedded_pool(2, "t-job2") as (pool, _workers):
        outcome = run_pipeline(
            _spec("transport", 2, 1, **SPREAD), lambda scene: pool.bind_job("job-two", scene)
        )
    _valid(outcome)
    used = outcome.stats["workers"]["per_worker_completed"]
    assert len(used) == 2, used  # both workers evaluated streams of this job


def test_killing_one_of_three_workers_mid_job_still_plans() -> None:
    with embedded_pool(3, "t-kill1") as (pool, _workers):
        box: dict[str, Any] = {}
        job = threading.Thread(
            target=lambda: box.update(
                outcome=run_pipeline(_spec("cook", 2, 0), lambda scene: pool.bind_job("job-kill1", scene))
            )
        )
        job.start()
        # SIGKILL a worker while it holds an evaluation of this job. A busy worker can answer between the
        # look and the kill (an evaluation takes milliseconds), so: until the pool has re-sent something a
        # killed worker held, kill another busy one (two of the three at most; one worker plans alone)
        resent = 0
        for _ in range(2):
            wait_until(
                lambda: (
                    not job.is_alive()
                    or (
                        any(w["alive"] and w["in_flight"] > 0 for w in pool.workers())
                        and pool.stats()["completed"] > 3
                    )
                ),
                60,
                "the job to keep the workers busy",
            )
            busy = next((w for w in pool.workers() if w["alive"] and w["in_flight"] > 0), None)
            if busy is None:
                break  # the job ended first
            os.kill(busy["pid"], signal.SIGKILL)
            gone: dict[str, Any] = {}
            wait_until(
                lambda busy=busy, gone=gone: _left(pool, busy["id"], gone), 60, "the pool to see the kill"
            )
            resent += gone.get("redispatched_from", 0)
            if resent:
                break
        job.join(150)
        assert not job.is_alive()
    assert resent >= 1, "no killed worker held an evaluation: the kills missed every busy moment"
    outcome = box["outcome"]
    _valid(outcome)
    assert outcome.stats["workers"]["redispatched"] >= 1  # the coordinator reports what it re-sent


def _left(pool: Any, worker_id: str, gone: dict[str, Any]) -> bool:
    """Whether the pool has seen the worker go (its row, while it is still listed, into ``gone``)."""
    row = next((w for w in pool.workers() if w["id"] == worker_id), None)
    if row is not None and row["alive"]:
        return False
    gone.update(row or {})
    return True


def test_killing_every_worker_fails_the_job_with_a_reason() -> None:
    with embedded_pool(2, "t-killall", no_worker_grace_s=3.0) as (pool, _workers):
        box: dict[str, Any] = {}
        job = threading.Thread(
            target=lambda: box.update(
                outcome=run_pipeline(
                    _spec("cook", 3, 1, budget=120), lambda scene: pool.bind_job("job-all", scene)
                )
            )
        )
        job.start()
        wait_until(lambda: pool.stats()["completed"] > 2, 60, "the job to start evaluating")
        started = time.monotonic()
        for w in pool.workers():
            os.kill(w["pid"], signal.SIGKILL)
        job.join(60)
        assert not job.is_alive(), "the job hangs on dead workers"
        took = time.monotonic() - started
    outcome = box["outcome"]
    assert outcome.status == "failed"
    assert "no live workers" in outcome.reason and "etamp worker" in outcome.reason
    assert took < 30  # the grace period plus the pool's check, not the 120 s budget


@pytest.mark.netns
def test_a_job_uses_workers_on_two_hosts(hosts) -> None:  # noqa: F811
    port = free_port()
    listen = [f"tcp/{host_ip}:{port}" for _, host_ip, _, _ in hosts] + [f"tcp/127.0.0.1:{port}"]
    with processes() as procs:
        # an isolated network of test namespaces: plain TCP off loopback is a choice made here
        procs.append(spawn(["router", "--insecure", *[a for ep in listen for a in ("--listen", ep)]]))
        for ns, host_ip, _, _ in hosts:
            cmd = worker_args(f"tcp/{host_ip}:{port}", "t-hosts-job", f"{ns}-w", mode="client")
            procs.append(
                subprocess.Popen(
                    ["ip", "netns", "exec", ns, *ETAMP, *cmd],
                    cwd=REPO,
                    env={**os.environ, "PYTHONPATH": str(REPO)},
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                )
            )
        with connected_pool([f"tcp/127.0.0.1:{port}"], "t-hosts-job", wait_for=2, wait_s=60) as pool:
            outcome = run_pipeline(
                _spec("transport", 2, 3, **SPREAD), lambda scene: pool.bind_job("job-hosts", scene)
            )
    _valid(outcome)
    used = outcome.stats["workers"]["per_worker_completed"]
    assert set(used) == {f"{ns}-w" for ns, *_ in hosts}, used
