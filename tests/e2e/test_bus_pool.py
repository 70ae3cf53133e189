"""The worker pool against real worker processes on loopback Zenoh: dispatch, faults, router mode."""

from __future__ import annotations

import os
import random
import signal
import threading
import time
from concurrent.futures import wait

import pytest

from domains.sleep_backend import SleepBackend, request_seed
from services.bus.config import coordinator_config, free_port
from services.bus.pool import EvaluationLost, WorkerPool, WorkersUnavailable, connected_pool
from services.coordinator.local_workers import LocalWorkers, embedded_pool
from services.planner.evaluation import EvalRequest
from tests.e2e.bus_support import SLEEP_SCENE, processes, spawn, wait_until, worker_args

pytestmark = pytest.mark.timeout(90)


def sleeps(n: int, ms: float) -> list[EvalRequest]:
    return [EvalRequest("sleep", (ms,), None, seed=i) for i in range(n)]


def expected(reqs: list[EvalRequest], scene: dict = SLEEP_SCENE) -> list[float]:
    """What the backend gives in-process (the draw only; without sleeping)."""
    seed = SleepBackend().build_world(scene).seed
    return [random.Random(request_seed(seed, r)).random() for r in reqs]


def test_two_workers_complete_everything_deterministically() -> None:
    with embedded_pool(2, "t-two", request_timeout_s=10) as (pool, workers):
        job = pool.bind_job("job-a", SLEEP_SCENE)
        assert job.capacity == 4  # 2 workers x 1 slot x 2 in flight
        reqs = sleeps(60, 10)
        results = [f.result(timeout=30) for f in [job.submit(r) for r in reqs]]
        assert all(r.ok for r in results)
        # the same answer as the backend in-process, whichever worker served it
        assert [r.outputs[0][1] for r in results] == expected(reqs)
        stats = pool.stats()
        assert stats["completed"] == 60 and stats["redispatched"] == 0 and stats["duplicates"] == 0
        assert set(stats["per_worker_completed"]) == set(workers.ids)
        assert min(stats["per_worker_completed"].values()) >= 15  # both took a share
        assert {r.worker for r in results} == set(workers.ids)
        rows = pool.workers()
        assert [r["alive"] for r in rows] == [True, True] and all(r["rss_mb"] > 10 for r in rows)
        assert sum(r["completed"] for r in rows) == 60 and all(r["in_flight"] == 0 for r in rows)
        job.close()


def test_worker_concurrency_runs_evaluations_side_by_side() -> None:
    with embedded_pool(1, "t-conc", concurrency=3, request_timeout_s=10) as (pool, _):
        job = pool.bind_job("job-c", SLEEP_SCENE)
        assert job.capacity == 6  # 3 slots x 2 in flight, learnt from the worker's hello
        t0 = time.monotonic()
        results = [f.result(timeout=30) for f in [job.submit(r) for r in sleeps(6, 400)]]
        wall = time.monotonic() - t0
        assert all(r.ok for r in results)
        # 2.4 s of sleeping done in well under 2.4 s: the three threads overlapped
        assert wall < 0.75 * sum(r.elapsed_s for r in results)
        assert pool.workers()[0]["concurrency"] == 3


def test_done_callbacks_may_call_back_into_the_pool() -> None:
    """A search that submits the next evaluation from a done-callback (and reads capacity)
    must not deadlock."""
    with embedded_pool(1, "t-chain", request_timeout_s=10) as (pool, _):
        job = pool.bind_job("job-chain", SLEEP_SCENE)
        seen: list[tuple[int, int]] = []
        finished = threading.Event()

        def step(i: int) -> None:
            def on_done(fut) -> None:
                assert fut.result().ok
                seen.append((i, pool.stats()["completed"] + job.capacity * 0))
                if i < 9:
                    step(i + 1)
                else:
                    finished.set()

            job.submit(EvalRequest("sleep", (1,), None, seed=i)).add_done_callback(on_done)

        step(0)
        assert finished.wait(20), f"chain stalled after {len(seen)} steps"
        assert [i for i, _ in seen] == list(range(10))


def test_a_slow_evaluation_times_out_and_is_retried_elsewhere_then_given_up() -> None:
    # an evaluation may wait behind one other per slot: the deadline is 2 x the request timeout (1.2 s)
    with embedded_pool(2, "t-timeout", request_timeout_s=0.6, max_attempts=2) as (pool, workers):
        job = pool.bind_job("job-t", SLEEP_SCENE)
        with pytest.raises(
            EvaluationLost, match=r"lost 2 times: .*did not answer within .*did not answer within"
        ):
            job.submit(EvalRequest("sleep", (3000,), None, seed=0)).result(timeout=20)
        stats = pool.stats()
        assert stats["timeouts"] == 2 and stats["redispatched"] == 1
        rows = {w["id"]: w for w in pool.workers()}
        assert [rows[w]["timeouts"] for w in workers.ids] == [1, 1]  # tried on both, not twice on one
        # the abandoned sleeps end: their late answers count as duplicates, and both serve again
        wait_until(lambda: pool.stats()["duplicates"] == 2, 20, "the late answers")
        assert job.submit(sleeps(1, 1)[0]).result(timeout=10).ok
        # an evaluation only slower than its deadline: retried elsewhere, and the first answer wins
        slow = job.submit(EvalRequest("sleep", (1500,), None, seed=1)).result(timeout=20)
        assert slow.ok and pool.stats()["timeouts"] == 3


def test_two_jobs_share_one_pool() -> None:
    other = {"family": "sleep", "seed": 99}
    with embedded_pool(2, "t-jobs", request_timeout_s=10) as (pool, workers):
        a, b = pool.bind_job("job-a", SLEEP_SCENE), pool.bind_job("job-b", other)
        reqs = sleeps(10, 1)
        ra = [f.result(timeout=20) for f in [a.submit(r) for r in reqs]]
        rb = [f.result(timeout=20) for f in [b.submit(r) for r in reqs]]
        assert [r.outputs[0][1] for r in ra] == expected(reqs)
        assert [r.outputs[0][1] for r in rb] == expected(reqs, other)
        a.close()
        with pytest.raises(Exception, match="closed"):
            a.submit(reqs[0]).result(timeout=5)
        assert b.submit(reqs[0]).result(timeout=10).ok
        assert max(pool.probe(wid)["worlds"] for wid in workers.ids) == 2


def test_sigkill_one_of_three_mid_run_loses_nothing() -> None:
    with embedded_pool(3, "t-kill", request_timeout_s=10) as (pool, workers):
        job = pool.bind_job("job-k", SLEEP_SCENE)
        reqs = sleeps(150, 20)
        futs = [job.submit(r) for r in reqs]
        wait_until(lambda: pool.stats()["completed"] >= 30, 20, "30 completions")
        victim = workers.ids[1]
        os.kill(workers.procs[1].pid, signal.SIGKILL)
        results = [f.result(timeout=30) for f in futs]
        assert all(r.ok for r in results)
        assert [r.outputs[0][1] for r in results] == expected(reqs)
        stats = pool.stats()
        assert stats["completed"] == 150  # every future resolved once; late replies count as duplicates
        assert stats["redispatched"] >= 1, stats
        rows = {w["id"]: w for w in pool.workers()}
        assert not rows[victim]["alive"] and rows[victim]["redispatched_from"] >= 1
        assert stats["workers_alive"] == 2
        # the killed worker completed what it finished before dying, the survivors the rest
        assert victim in {r.worker for r in results}
        assert sum(stats["per_worker_completed"].values()) == 150


def test_sigkill_of_a_worker_holding_batches_loses_nothing() -> None:
    """Workers of 4 slots get their evaluations in batches; one killed mid-run leaves batches answered in
    part: the rest goes to the others, every future resolves once, with the value it would have had."""
    with embedded_pool(3, "t-killb", concurrency=4, request_timeout_s=10) as (pool, workers):
        job = pool.bind_job("job-kb", SLEEP_SCENE)
        reqs = sleeps(240, 20)
        futs = [job.submit(r) for r in reqs]
        wait_until(lambda: pool.stats()["completed"] >= 40, 30, "40 completions")
        assert pool.stats()["batches"] < pool.stats()["dispatched"], "several evaluations per message"
        victim = workers.ids[2]
        os.kill(workers.procs[2].pid, signal.SIGKILL)
        results = [f.result(timeout=60) for f in futs]
        assert [r.outputs[0][1] for r in results] == expected(reqs)
        stats = pool.stats()
        assert stats["completed"] == 240 and stats["failed"] == 0 and stats["redispatched"] >= 1, stats
        assert {w["id"]: w for w in pool.workers()}[victim]["redispatched_from"] >= 1


def test_sigterm_mid_run_hands_nothing_back_twice() -> None:
    with embedded_pool(2, "t-term", request_timeout_s=10) as (pool, workers):
        job = pool.bind_job("job-t", SLEEP_SCENE)
        reqs = sleeps(30, 100)
        futs = [job.submit(r) for r in reqs]
        wait_until(lambda: pool.stats()["completed"] >= 4, 20, "some completions")
        workers.procs[0].send_signal(signal.SIGTERM)
        assert workers.procs[0].wait(timeout=20) == 0
        results = [f.result(timeout=30) for f in futs]
        assert all(r.ok for r in results)
        stats = pool.stats()
        # what the leaving worker held it finished; nothing was lost, re-run or delivered twice
        assert stats["redispatched"] == 0 and stats["duplicates"] == 0, repr((stats, pool.workers()))
        assert stats["per_worker_completed"][workers.ids[0]] >= 1, stats  # at least what it was running


def test_kill_all_workers_fails_outstanding_with_a_clear_reason() -> None:
    with embedded_pool(2, "t-all", request_timeout_s=10, no_worker_grace_s=1.5) as (pool, workers):
        job = pool.bind_job("job-x", SLEEP_SCENE)
        futs = [job.submit(r) for r in sleeps(20, 300)]
        time.sleep(0.3)
        t0 = time.monotonic()
        for p in workers.procs:
            os.kill(p.pid, signal.SIGKILL)
        _, not_done = wait(futs, timeout=10)
        assert not not_done, "a job must never hang on dead workers"
        assert time.monotonic() - t0 < 6
        errors = [f.exception() for f in futs if f.exception() is not None]
        assert errors and all(isinstance(e, WorkersUnavailable) for e in errors)
        msg = str(errors[0])
        assert (
            "no live workers in deployment 't-all' for 1.5 s" in msg
            and "etamp worker --connect tcp/127.0.0.1:" in msg
        )
        # a new evaluation while none is alive fails too, instead of waiting forever
        with pytest.raises(WorkersUnavailable):
            job.submit(sleeps(1, 1)[0]).result(timeout=5)


def test_a_request_that_crashes_workers_is_given_up_after_max_attempts() -> None:
    with embedded_pool(3, "t-crash", request_timeout_s=10, max_attempts=2) as (pool, workers):
        job = pool.bind_job("job-c", SLEEP_SCENE)
        with pytest.raises(
            EvaluationLost, match=r"lost 2 times: .*left the deployment.*; .*left the deployment"
        ):
            job.submit(EvalRequest("crash", (70,), None, seed=0)).result(timeout=20)
        wait_until(lambda: sum(p.poll() is not None for p in workers.procs) == 2, 10, "two crashed workers")
        assert sorted(p.poll() for p in workers.procs if p.poll() is not None) == [70, 70]
        assert job.submit(sleeps(1, 1)[0]).result(timeout=10).ok  # the third worker still serves
        assert pool.stats()["redispatched"] == 1


def test_a_hung_worker_is_dropped_by_its_lease_and_its_work_re_sent() -> None:
    with embedded_pool(2, "t-hang", request_timeout_s=30) as (pool, workers):
        job = pool.bind_job("job-h", SLEEP_SCENE)
        futs = [job.submit(r) for r in sleeps(60, 30)]
        wait_until(lambda: pool.stats()["completed"] >= 6, 20, "some completions")
        hung = workers.procs[0]
        os.kill(hung.pid, signal.SIGSTOP)
        try:
            t0 = time.monotonic()
            wait_until(
                lambda: not {w["id"]: w for w in pool.workers()}[workers.ids[0]]["alive"],
                10,
                "the lease to expire",
            )
            lost_after = time.monotonic() - t0
            results = [f.result(timeout=30) for f in futs]
        finally:
            os.kill(hung.pid, signal.SIGCONT)
        assert all(r.ok for r in results)
        assert lost_after < 5, f"a hung worker took {lost_after:.1f} s to be dropped (lease 2 s)"
        assert pool.stats()["redispatched"] >= 1


def test_router_mode_workers_and_coordinator_as_clients() -> None:
    port = free_port()
    router = f"tcp/127.0.0.1:{port}"
    with processes() as procs:
        procs.append(spawn(["router", "--listen", router]))
        for i in range(2):
            procs.append(spawn(worker_args(router, "t-router", f"rw{i}", mode="client")))
        with connected_pool([router], "t-router", wait_for=2, wait_s=30, request_timeout_s=10) as pool:
            job = pool.bind_job("job-r", SLEEP_SCENE)
            reqs = sleeps(40, 5)
            results = [f.result(timeout=30) for f in [job.submit(r) for r in reqs]]
            assert all(r.ok for r in results)
            assert {r.worker for r in results} == {"rw0", "rw1"}
            # another deployment on the same router sees none of these workers
            other = WorkerPool(config=coordinator_config(connect=[router]), deployment="t-other")
            try:
                with pytest.raises(
                    WorkersUnavailable, match="only 0 of 1 workers joined deployment 't-other'"
                ):
                    other.wait_for_workers(1, timeout_s=1.0)
            finally:
                other.close()
        # the container health check: live and answering, or not
        check = ["worker", "--health-check", "--connect", router, "--deployment", "t-router", "--id"]
        assert spawn([*check, "rw0"]).wait(timeout=30) == 0
        assert spawn([*check, "no-such-worker"]).wait(timeout=30) == 1
        for p in procs[1:]:
            p.send_signal(signal.SIGTERM)
        assert [p.wait(timeout=10) for p in procs[1:]] == [0, 0]


def test_local_workers_report_a_worker_that_cannot_start() -> None:
    pool = WorkerPool(config=coordinator_config(), deployment="t-bad")
    try:
        lw = LocalWorkers(1, "tcp/127.0.0.1:1", "t-bad", pool=pool, extra_args=["--concurrency", "0"])
        with pytest.raises(WorkersUnavailable, match="exited with code 2"):
            lw.__enter__()
    finally:
        pool.close()


def test_a_worker_started_before_its_router_joins_when_the_router_comes_up() -> None:
    router = f"tcp/127.0.0.1:{free_port()}"
    with processes() as procs:
        procs.append(spawn(worker_args(router, "t-early", "early", mode="client")))
        time.sleep(1.0)  # the worker is waiting for the router
        assert procs[0].poll() is None
        procs.append(spawn(["router", "--listen", router]))
        with connected_pool([router], "t-early", wait_for=1, wait_s=40) as pool:
            job = pool.bind_job("job-e", SLEEP_SCENE)
            assert job.submit(sleeps(1, 1)[0]).result(timeout=20).worker == "early"
