"""One measuring round of ``etamp bench dispatch``, runnable against any source tree of the project.

``python bench/dispatch_round.py SPEC_JSON`` with ``PYTHONPATH`` set to a tree measures that tree's pool: it
uses only what every version has (``embedded_pool``, ``LocalWorkers``, ``connected_pool``, ``bind_job``,
``submit``, the ``sleep`` family), so ``--against SRC`` compares like with like. It prints one JSON object.

Rows:

- ``overhead``: the 0 ms sleep stream on one worker, in process (the backend called directly), one at a time
  over the bus (round trip) and all at once (pipelined): microseconds per evaluation.
- ``fleet``: ``workers`` processes of ``concurrency`` slots each on the ``ms`` sleep stream, run closed-loop
  as the tree search runs them: as many evaluations in flight as the pool's capacity, a new one submitted as
  each ends. Per row: evaluations/s against the ideal (slots x 1000 / ms), the coordinator's CPU per
  evaluation (this process's CPU time over the run: the pool, its Zenoh threads, the submitting code), the
  workers' and the router's CPU per evaluation (their processes' CPU time), p50 / p99 latency from submission
  to result, and the load average before and after.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import threading
import time
from contextlib import ExitStack, contextmanager
from typing import Any

SLEEP_SCENE = {"family": "sleep", "seed": 0}


def _cpu_s(pids: list[int]) -> float:
    """User + system CPU seconds of these processes so far (Linux)."""
    total = 0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])
        except (OSError, IndexError, ValueError):
            pass
    return total / os.sysconf("SC_CLK_TCK")


def _percentile(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    pos = (len(xs) - 1) * q / 100
    lo = int(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def closed_loop(job: Any, total: int, in_flight: int, ms: float) -> dict[str, Any]:
    """``total`` evaluations with ``in_flight`` outstanding at all times; latencies in seconds."""
    from services.planner.evaluation import EvalRequest

    lock = threading.Lock()
    done = threading.Event()
    latencies: list[float] = []
    failures: list[str] = []
    state = {"next": 0, "left": total}

    def submit() -> None:
        with lock:
            if state["next"] >= total:
                return
            i = state["next"]
            state["next"] += 1
        t0 = time.perf_counter()
        fut = job.submit(EvalRequest("sleep", (ms,), None, seed=i))
        fut.add_done_callback(lambda f: finished(f, t0))

    def finished(fut: Any, t0: float) -> None:
        latency = time.perf_counter() - t0
        error = fut.exception()
        with lock:
            latencies.append(latency)
            if error is not None or not fut.result().ok:
                failures.append(str(error or fut.result().reason))
            state["left"] -= 1
            last = state["left"] == 0
        if last:
            done.set()
        else:
            submit()

    for _ in range(min(in_flight, total)):
        submit()
    if not done.wait(600):
        raise RuntimeError(f"{state['left']} of {total} evaluations did not end within 600 s")
    if failures:
        raise RuntimeError(f"{len(failures)} evaluations failed, e.g. {failures[0]}")
    return {"latencies": latencies}


@contextmanager
def _deployment(mode: str, workers: int, concurrency: int, tag: str) -> Any:
    """``peer``: the embedded pool with local workers (no router); ``router``: an ``etamp router`` process,
    the workers and the pool its clients. Yields (pool, worker pids, router pids)."""
    if mode == "peer":
        from services.coordinator.local_workers import embedded_pool

        with embedded_pool(workers, tag, concurrency=concurrency, request_timeout_s=120) as (pool, local):
            yield pool, local.pids(), []
        return
    from services.bus.config import free_port
    from services.bus.pool import connected_pool
    from services.coordinator.local_workers import ETAMP, REPO, LocalWorkers

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    router = subprocess.Popen(
        [*ETAMP, "router", "--listen", endpoint], cwd=REPO, env=env, stderr=subprocess.DEVNULL
    )
    try:
        with ExitStack() as stack:
            pool = stack.enter_context(connected_pool([endpoint], tag, request_timeout_s=120))
            local = stack.enter_context(
                LocalWorkers(workers, endpoint, tag, pool=pool, mode="client", concurrency=concurrency)
            )
            yield pool, local.pids(), [router.pid]
    finally:
        router.terminate()
        router.wait(10)


def fleet(mode: str, workers: int, concurrency: int, evals_per_slot: int, ms: float) -> dict[str, Any]:
    slots = workers * concurrency
    with _deployment(mode, workers, concurrency, f"bench-{mode}-{workers}x{concurrency}") as (pool, wp, rp):
        job = pool.bind_job("bench", SLEEP_SCENE)
        in_flight = job.capacity
        closed_loop(job, 2 * in_flight, in_flight, ms)  # warm: every worker builds its world
        time.sleep(0.5)
        total = slots * evals_per_slot
        load0 = os.getloadavg()[0]
        w0, r0, c0, t0 = _cpu_s(wp), _cpu_s(rp), time.process_time(), time.perf_counter()
        run = closed_loop(job, total, in_flight, ms)
        wall = time.perf_counter() - t0
        cpu, wcpu, rcpu = time.process_time() - c0, _cpu_s(wp) - w0, _cpu_s(rp) - r0
        load1 = os.getloadavg()[0]
        job.close()
    lat = run["latencies"]
    ideal = slots * 1000.0 / ms
    return {
        "mode": mode,
        "workers": workers,
        "concurrency": concurrency,
        "slots": slots,
        "in_flight": in_flight,
        "evals": total,
        "evals_per_s": total / wall,
        "ideal_per_s": ideal,
        "efficiency": total / wall / ideal,
        "coordinator_us": cpu / total * 1e6,
        "workers_us": wcpu / total * 1e6,
        "router_us": rcpu / total * 1e6 if rp else None,
        "p50_ms": _percentile(lat, 50) * 1e3,
        "p99_ms": _percentile(lat, 99) * 1e3,
        "load_before": load0,
        "load_after": load1,
    }


def overhead(n: int) -> dict[str, Any]:
    """Per-evaluation cost of the 0 ms stream: in process, and one worker over Zenoh (one at a time, and
    all at once)."""
    from domains.backends import get_backend
    from services.coordinator.local_workers import embedded_pool
    from services.planner.evaluation import EvalRequest

    backend = get_backend("sleep")
    world = backend.build_world(SLEEP_SCENE)
    reqs = [EvalRequest("sleep", (0,), None, seed=i) for i in range(n)]
    t0 = time.perf_counter()
    for r in reqs:
        backend.evaluate(world, r)
    direct = (time.perf_counter() - t0) / n
    with embedded_pool(1, "bench-ovh", request_timeout_s=60) as (pool, _):
        job = pool.bind_job("bench", SLEEP_SCENE)
        for f in [job.submit(r) for r in reqs[:20]]:
            f.result(timeout=30)
        t0 = time.perf_counter()
        for r in reqs:
            job.submit(r).result(timeout=30)
        seq = (time.perf_counter() - t0) / n
        c0, t0 = time.process_time(), time.perf_counter()
        for f in [job.submit(r) for r in reqs]:
            f.result(timeout=60)
        piped, piped_cpu = (time.perf_counter() - t0) / n, (time.process_time() - c0) / n
        job.close()
    return {
        "direct_us": direct * 1e6,
        "zenoh_round_trip_us": seq * 1e6,
        "zenoh_pipelined_us": piped * 1e6,
        "overhead_round_trip_us": (seq - direct) * 1e6,
        "overhead_pipelined_us": (piped - direct) * 1e6,
        "pipelined_coordinator_us": piped_cpu * 1e6,
    }


def main(spec: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"load_start": os.getloadavg()[0]}
    if spec.get("overhead_evals"):
        out["overhead"] = overhead(int(spec["overhead_evals"]))
    out["fleet"] = [
        fleet(spec.get("mode", "peer"), w, c, int(spec["evals_per_slot"]), float(spec["ms"]))
        for w, c in spec.get("fleet", [])
    ]
    return out


if __name__ == "__main__":
    result = main(json.loads(sys.argv[1]))
    result["median_coordinator_us"] = (
        statistics.median(r["coordinator_us"] for r in result["fleet"]) if result["fleet"] else None
    )
    print(json.dumps(result))
