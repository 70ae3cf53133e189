"""``etamp bench coordinators``: the figures of issue 18 (coordinators on a PostgreSQL job queue).

Everything runs on a private PostgreSQL cluster (bench.pgcluster, fsync on) started for the run.

1. **throughput**: ``--jobs`` transport-1 jobs (the real planner), submitted at once to an HTTP-only API,
   run by 1 and by 2 ``etamp coordinator`` processes that share ``--workers`` worker processes behind one
   Zenoh router; wall time from the first submission to the last end, jobs per minute, and the ratio of
   2 coordinators to 1 (measured in the same run).
2. **store**: what the store costs a job, SQLite file against PostgreSQL, in one process: (a) the store's
   own statements for one job as the service makes them (create, claim, recording name, lease renewal,
   three progress saves, finish, two reads and a listing), (b) a job through the queue with a runner that
   returns at once (submit, the new-job signal, claim, run, outcome, end event back to the API side), one
   job at a time. Per-job medians and the PostgreSQL - SQLite difference (target < 20 ms).
3. **failover**: a job runs on one of two coordinators (a runner that takes ``--job-s`` seconds); its
   coordinator is killed with SIGKILL; seconds until the other runs it (target: within the lease,
   ``--lease-s``, default 10 s: < 15 s), and until it succeeded. ``--repeats`` times, a fresh coordinator
   replacing the killed one each time.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import psutil

from bench import report

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]


# -- runners for the store and failover parts (the throughput part runs the planner) ----------------------


class _TimedRunner:
    """Reports progress and succeeds after ``seconds`` (0: at once); stops when cancelled."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds

    def run(
        self, job_id: str, spec: Any, *, progress: Any, cancel: threading.Event, recording_path: Any
    ) -> Any:
        from services.coordinator.spec import JobOutcome

        t0 = time.monotonic()
        i = 0
        while time.monotonic() - t0 < self.seconds:
            if cancel.wait(0.05):
                return JobOutcome(status="cancelled")
            i += 1
            progress({"phase": "search", "iterations": i, "elapsed_s": round(time.monotonic() - t0, 3)})
        return JobOutcome(status="succeeded", plan={"actions": [], "cost": 0.0}, stats={"iterations": i})

    def workers(self) -> list[dict[str, Any]]:
        return [{"id": "bench-timed", "alive": True, "in_flight": 0}]

    def close(self) -> None:
        pass


def make_timed_runner(**_: Any) -> _TimedRunner:
    """``--runner-factory bench.coordinators:make_timed_runner``; ETAMP_BENCH_JOB_S sets the job's length."""
    return _TimedRunner(float(os.environ.get("ETAMP_BENCH_JOB_S", "0")))


# -- processes ------------------------------------------------------------------------------------------


class _Procs:
    def __init__(self, tmp: Path, db_url: str) -> None:
        self.tmp, self.db_url = tmp, db_url
        self.env = {**os.environ, "PYTHONPATH": str(REPO), "RERUN_TELEMETRY": "false"}
        self.all: list[subprocess.Popen[bytes]] = []
        self.recordings = tmp / "recordings"

    def spawn(self, name: str, args: list[str], env: dict[str, str] | None = None) -> subprocess.Popen[bytes]:
        log = open(self.tmp / f"{name}.log", "wb")  # noqa: SIM115
        proc = subprocess.Popen(
            [*ETAMP, *args],
            cwd=REPO,
            env={**self.env, **(env or {})},
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        log.close()
        self.all.append(proc)
        return proc

    def wait_line(self, name: str, proc: subprocess.Popen[bytes], prefix: str, timeout: float = 90) -> str:
        deadline = time.monotonic() + timeout
        while True:
            for line in (self.tmp / f"{name}.log").read_text(errors="replace").splitlines():
                if line.startswith(prefix):
                    return line
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{name} did not start: {(self.tmp / f'{name}.log').read_text()[-2000:]}")
            time.sleep(0.05)

    def api(self) -> httpx.Client:
        proc = self.spawn(
            "api",
            [
                "serve",
                "--db",
                self.db_url,
                "--coordinators",
                "0",
                "--port",
                "0",
                "--data-dir",
                str(self.tmp / "api"),
                "--recordings-dir",
                str(self.recordings),
                "--log-level",
                "warning",
            ],
        )
        url = self.wait_line("api", proc, "etamp serve: http://").split()[2]
        return httpx.Client(base_url=url, timeout=30)

    def coordinator(
        self, name: str, args: list[str], env: dict[str, str] | None = None
    ) -> subprocess.Popen[bytes]:
        proc = self.spawn(
            name,
            [
                "coordinator",
                "--db",
                self.db_url,
                "--id",
                name,
                "--recordings-dir",
                str(self.recordings),
                "--log-level",
                "warning",
                *args,
            ],
            env,
        )
        self.wait_line(name, proc, f"etamp coordinator {name}:")
        return proc

    def stop(self, proc: subprocess.Popen[bytes]) -> None:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)

    def close(self) -> None:
        for proc in reversed(self.all):
            self.stop(proc)


def _wait_finished(client: httpx.Client, ids: list[str], timeout: float) -> list[dict[str, Any]]:
    """Polls one listing (not one request per job: the API shares the machine with what it measures)."""
    deadline = time.monotonic() + timeout
    wanted = set(ids)
    while True:
        page = client.get("/jobs", params={"limit": 200}).json()["items"]
        jobs = [j for j in page if j["id"] in wanted]
        if len(jobs) == len(wanted) and all(j["state"] in ("succeeded", "failed", "cancelled") for j in jobs):
            return jobs
        if time.monotonic() > deadline:
            raise RuntimeError(f"jobs unfinished after {timeout} s: {[j['state'] for j in jobs]}")
        time.sleep(0.1)


# -- 1. throughput --------------------------------------------------------------------------------------


def throughput(
    cluster: Any, *, jobs: int, workers: int, counts: list[int], budget_s: float, rounds: int
) -> list[dict[str, Any]]:
    """``rounds`` rounds, each running every coordinator count once in turn: a burst of load from the
    machine's other users then falls on every configuration alike (the report takes medians)."""
    from services.bus.config import free_port
    from services.jobs.store_postgres import migrate

    rows = []
    with tempfile.TemporaryDirectory(prefix="etamp-bench-coord-") as d:
        tmp = Path(d)
        url = cluster.create_database("throughput")
        migrate(url)
        procs = _Procs(tmp, url)
        try:
            endpoint = f"tcp/127.0.0.1:{free_port()}"
            router = procs.spawn("router", ["router", "--listen", endpoint])
            time.sleep(1.0)
            for i in range(workers):
                procs.spawn(
                    f"worker{i}",
                    [
                        "worker",
                        "--connect",
                        endpoint,
                        "--mode",
                        "client",
                        "--deployment",
                        "bench",
                        "--id",
                        f"w{i}",
                        "--concurrency",
                        "1",
                        "--log-level",
                        "WARNING",
                    ],
                )
            client = procs.api()
            for r, n in ((r, n) for r in range(rounds) for n in counts):
                coords = [
                    procs.coordinator(
                        f"c{n}-{r}-{i}",
                        [
                            "--connect",
                            endpoint,
                            "--deployment",
                            "bench",
                            "--workers",
                            str(workers),
                            "--max-running",
                            "1",
                        ],
                    )
                    for i in range(n)
                ]
                while client.get("/health/ready").status_code != 200:
                    time.sleep(0.1)
                # a warm-up job per coordinator (imports, SymK's first run), not counted
                warm = [_post(client, seed=1000 + i, budget_s=budget_s) for i in range(n)]
                _wait_finished(client, warm, 300)
                t0 = time.monotonic()
                cpu0, ours0 = psutil.cpu_times(), _cpu_seconds(procs.all)
                ids = [_post(client, seed=s, budget_s=budget_s) for s in range(jobs)]
                done = _wait_finished(client, ids, 60 + 30 * jobs)
                wall = time.monotonic() - t0
                cpu1, ours1 = psutil.cpu_times(), _cpu_seconds(procs.all)
                total = sum(cpu1) - sum(cpu0)
                busy = 1 - (cpu1.idle - cpu0.idle) / total if total > 0 else 0.0
                ok = sum(1 for j in done if j["state"] == "succeeded")
                per_coord = {
                    c: sum(1 for j in done if j["coordinator"] == c)
                    for c in sorted({j["coordinator"] for j in done})
                }
                rows.append(
                    {
                        "round": r,
                        "coordinators": n,
                        "jobs": jobs,
                        "succeeded": ok,
                        "wall_s": round(wall, 2),
                        "jobs_per_min": round(60 * jobs / wall, 1),
                        "workers": workers,
                        "per_coordinator": per_coord,
                        "attempts_max": max(j["attempts"] for j in done),
                        "machine_busy": round(busy, 3),
                        "cpu_s_per_job": round((ours1 - ours0) / jobs, 3),
                    }
                )
                print(
                    f"throughput round {r}: {n} coordinator(s): {jobs} jobs in {wall:.1f} s ({ok} succeeded, "
                    f"machine {busy:.0%} busy)",
                    flush=True,
                )
                for proc in coords:
                    procs.stop(proc)
            del router
        finally:
            procs.close()
    return rows


def _cpu_seconds(popens: list[subprocess.Popen[bytes]]) -> float:
    """CPU time of these processes and their children so far (SymK runs as a child of a coordinator)."""
    total = 0.0
    for p in popens:
        try:
            proc = psutil.Process(p.pid)
            for q in [proc, *proc.children(recursive=True)]:
                t = q.cpu_times()
                total += t.user + t.system + t.children_user + t.children_system
        except psutil.Error:
            continue
    return total


def _post(client: httpx.Client, *, seed: int, budget_s: float) -> str:
    body = {"task": {"family": "transport", "bodies": 1, "seed": seed}, "budget_s": budget_s, "seed": 0}
    resp = client.post("/jobs", json=body)
    resp.raise_for_status()
    return resp.json()["id"]


# -- 2. store overhead ----------------------------------------------------------------------------------


def _store_ops(store: Any, n: int, tag: str) -> list[float]:
    """Seconds of the store's statements for each of ``n`` jobs, as the service makes them."""
    from services.jobs.store import Ending

    out = []
    for i in range(n):
        job_id = f"{tag}{i:05d}"
        t0 = time.perf_counter()
        store.create(job_id, {"task": {"family": "transport", "bodies": 1, "seed": i}, "k": 50}, time.time())
        rec = store.claim("bench", 10.0, time.time())
        store.set_recording(rec.id, f"{rec.id}.rrd", coordinator="bench", attempt=rec.attempts)
        store.renew(rec.id, "bench", rec.attempts, 10.0)
        for k in range(3):
            store.save_progress(
                rec.id,
                {"phase": "search", "iterations": k, "best_cost": None},
                coordinator="bench",
                attempt=rec.attempts,
            )
        store.finish(
            rec.id,
            Ending(
                "succeeded",
                plan={"actions": [{"name": "pick"}] * 4, "cost": 1.0},
                stats={"iterations": 3},
                summary={"cost": 1.0, "actions": 4},
            ),
            time.time(),
            coordinator="bench",
            attempt=rec.attempts,
        )
        store.get(rec.id)
        store.get(rec.id)
        store.list(limit=20)
        out.append(time.perf_counter() - t0)
    return out


def _queue_jobs(store: Any, n: int) -> list[float]:
    """Seconds from submission to the API side's end event, one job at a time, with an instant runner."""
    from services.coordinator.spec import JobSpec
    from services.jobs.board import JobBoard
    from services.jobs.job_queue import JobQueue

    ended: dict[str, threading.Event] = {}
    lock = threading.Lock()

    def end_of(job_id: str) -> threading.Event:
        with lock:
            return ended.setdefault(job_id, threading.Event())

    class _Hub:  # the board's EventSink (as api.events.EventHub, without an event loop)
        def publish(
            self, job_id: str, kind: str, data: dict[str, Any], *, event_id: int | None = None
        ) -> None:
            if kind == "end":
                end_of(job_id).set()

    queue = JobQueue(store, _TimedRunner(0.0), coordinator_id="bench-q", max_running=1, poll_interval_s=1.0)
    board = JobBoard(store, _Hub())
    board.start()
    queue.start()
    spec = JobSpec.model_validate({"task": {"family": "transport", "bodies": 1, "seed": 0}})
    out = []
    try:
        for _ in range(n):
            t0 = time.perf_counter()
            record = board.submit(spec)  # the end may come before submit returns: end_of() keeps it
            if not end_of(record.id).wait(10):
                raise RuntimeError(f"job {record.id} did not end")
            out.append(time.perf_counter() - t0)
    finally:
        queue.stop(5)
        board.stop()
    return out


def store_overhead(cluster: Any, *, jobs: int) -> dict[str, Any]:
    from services.jobs.store_postgres import PostgresJobStore, migrate
    from services.jobs.store_sqlite import SqliteJobStore

    result: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="etamp-bench-store-") as d:
        url = cluster.create_database("store")
        migrate(url)
        stores = {"sqlite": SqliteJobStore(Path(d) / "jobs.sqlite3"), "postgresql": PostgresJobStore(url)}
        try:
            for store in stores.values():
                _store_ops(store, 20, "warm")  # connections, caches
            ops = {name: [] for name in stores}
            queue = {name: [] for name in stores}
            # interleaved rounds, so a burst of load on the shared machine hits both stores alike
            rounds = 4
            for r in range(rounds):
                for name, store in stores.items():
                    ops[name] += _store_ops(store, jobs // rounds, f"r{r}")
                    queue[name] += _queue_jobs(store, max(1, jobs // (4 * rounds)))
            for name in stores:
                result[name] = {
                    "store_ms": round(1000 * statistics.median(ops[name]), 2),
                    "store_p90_ms": round(1000 * _p90(ops[name]), 2),
                    "queue_ms": round(1000 * statistics.median(queue[name]), 2),
                    "queue_p90_ms": round(1000 * _p90(queue[name]), 2),
                    "jobs": len(ops[name]),
                    "queue_jobs": len(queue[name]),
                }
        finally:
            for store in stores.values():
                store.close()
    result["difference_ms"] = {
        k: round(result["postgresql"][k] - result["sqlite"][k], 2) for k in ("store_ms", "queue_ms")
    }
    print(f"store: {json.dumps(result)}", flush=True)
    return result


def _p90(xs: list[float]) -> float:
    return sorted(xs)[min(len(xs) - 1, int(0.9 * len(xs)))]


# -- 3. failover ----------------------------------------------------------------------------------------


def failover(cluster: Any, *, repeats: int, lease_s: float, job_s: float) -> list[dict[str, Any]]:
    from services.jobs.store_postgres import migrate

    rows = []
    with tempfile.TemporaryDirectory(prefix="etamp-bench-failover-") as d:
        tmp = Path(d)
        url = cluster.create_database("failover")
        migrate(url)
        procs = _Procs(tmp, url)
        env = {"ETAMP_BENCH_JOB_S": str(job_s)}
        args = ["--lease-s", str(lease_s), "--runner-factory", "bench.coordinators:make_timed_runner"]
        try:
            client = procs.api()
            coords = {name: procs.coordinator(name, args, env) for name in ("f0", "f1")}
            for r in range(repeats):
                job_id = client.post("/jobs", json={"task": {"family": "transport", "bodies": 1}}).json()[
                    "id"
                ]
                while not (job := client.get(f"/jobs/{job_id}").json())["progress"].get("iterations"):
                    time.sleep(0.05)
                owner = job["coordinator"]
                time.sleep(lease_s * 0.5)  # the kill lands anywhere in a renewal period
                coords[owner].send_signal(signal.SIGKILL)
                coords[owner].wait(10)
                killed = time.monotonic()
                rerun = None
                while True:
                    job = client.get(f"/jobs/{job_id}").json()
                    if rerun is None and job["attempts"] >= 2 and job["state"] == "running":
                        rerun = time.monotonic() - killed
                    if job["state"] in ("succeeded", "failed", "cancelled"):
                        break
                    if time.monotonic() - killed > 10 * lease_s + 2 * job_s:
                        raise RuntimeError(f"the job was not re-run: {job}")
                    time.sleep(0.05)
                done = time.monotonic() - killed
                rows.append(
                    {
                        "repeat": r,
                        "killed": owner,
                        "rerun_by": job["coordinator"],
                        "state": job["state"],
                        "attempts": job["attempts"],
                        "rerun_s": round(rerun or done, 2),
                        "done_s": round(done, 2),
                    }
                )
                print(
                    f"failover {r}: re-run after {rows[-1]['rerun_s']} s, {job['state']} after {done:.1f} s",
                    flush=True,
                )
                replacement = f"f{2 + r}"
                del coords[owner]
                coords[replacement] = procs.coordinator(replacement, args, env)
        finally:
            procs.close()
    return rows


# -- report ---------------------------------------------------------------------------------------------


def render(result: dict[str, Any], command: str) -> str:
    lines = [f"# Coordinators on a PostgreSQL job queue (`{command}`)", ""]
    if result.get("throughput"):
        rows = result["throughput"]
        counts = sorted({r["coordinators"] for r in rows})
        med = {n: statistics.median(r["wall_s"] for r in rows if r["coordinators"] == n) for n in counts}
        first = rows[0]
        lines += [
            "## Throughput: transport-1 jobs, the real planner",
            "",
            f"{first['jobs']} jobs submitted at once to an HTTP-only API; "
            f"{first['workers']} worker processes behind one Zenoh router; "
            f"coordinators with --max-running 1; {len(rows) // len(counts)} round(s), "
            "each running every configuration in turn.",
            "",
        ]
        cells = []
        for n in counts:
            mine = [r for r in rows if r["coordinators"] == n]
            cells.append(
                [
                    *(
                        n,
                        f"{med[n]:.2f}",
                        f"{60 * first['jobs'] / med[n]:.1f}",
                        report.ratio(med[counts[0]], med[n]),
                    ),
                    ", ".join(str(r["wall_s"]) for r in mine),
                    ", ".join(f"{r.get('machine_busy', 0):.0%}" for r in mine),
                    f"{statistics.median(r.get('cpu_s_per_job', 0) for r in mine):.3f}",
                    f"{sum(r['succeeded'] for r in mine)}/{sum(r['jobs'] for r in mine)}",
                ]
            )
        header = ["coordinators", "median wall s", "jobs/min", "x of the fewest", "wall s per round"]
        header += ["machine CPU busy", "CPU s per job", "succeeded"]
        lines.append(report.markdown_table(header, cells, "rrrrllrr"))
        lines += [
            "",
            "Machine CPU busy: all cores, every process of the machine (other users' too) during each "
            "batch; CPU s per job: the API, coordinators (with their SymK runs), workers and router of "
            "this benchmark. A second coordinator can only help while cores are idle.",
            "",
        ]
    if result.get("store"):
        s = result["store"]
        lines += [
            "## Store overhead per job: SQLite file vs PostgreSQL (target: < 20 ms more)",
            "",
        ]
        d = s["difference_ms"]
        cells = [
            [
                name,
                f"{s[name]['store_ms']} ({s[name]['store_p90_ms']})",
                f"{s[name]['queue_ms']} ({s[name]['queue_p90_ms']})",
            ]
            for name in ("sqlite", "postgresql")
        ]
        cells.append(["PostgreSQL - SQLite", f"{d['store_ms']:+}", f"{d['queue_ms']:+}"])
        header = [
            "store",
            "statements of one job, median ms (p90)",
            "one job through the queue, median ms (p90)",
        ]
        lines += [
            report.markdown_table(header, cells, "lrr"),
            "",
            f"Statements: create, claim, recording name, lease renewal, 3 progress saves, finish, 2 reads, "
            f"a listing ({s['sqlite']['jobs']} jobs each). Through the queue: submit, new-job signal, claim, "
            f"an instant runner, outcome, end event to the API side ({s['sqlite']['queue_jobs']} jobs each, "
            "one at a time). Both in one process, interleaved rounds.",
            "",
        ]
    if result.get("failover"):
        rows = result["failover"]
        rerun = [r["rerun_s"] for r in rows]
        lines += [
            f"## Failover: a coordinator killed with SIGKILL mid-job (lease {result['lease_s']:g} s, "
            "target < 15 s)",
            "",
            report.markdown_table(
                ["repeat", "re-run by", "seconds until re-run", "state", "seconds until done"],
                ([r[k] for k in ("repeat", "rerun_by", "rerun_s", "state", "done_s")] for r in rows),
                "rlrlr",
            ),
        ]
        lines += [
            "",
            f"Re-run after a median of {statistics.median(rerun):.2f} s (max {max(rerun):.2f} s): the "
            "lease runs out (at most one lease after its last renewal), a sweep (every third of a lease "
            "on each coordinator, every 2 s on each API) re-queues the job, and the new-job signal wakes "
            f"an idle coordinator. A job takes {result['job_s']:g} s (a timed runner).",
            "",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="etamp bench coordinators", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--parts",
        nargs="+",
        default=["throughput", "store", "failover"],
        choices=("throughput", "store", "failover"),
    )
    ap.add_argument("--jobs", type=int, default=20, help="transport-1 jobs per throughput run (default 20)")
    ap.add_argument(
        "--workers", type=int, default=2, help="worker processes for the throughput runs (default 2)"
    )
    ap.add_argument(
        "--coordinators", type=int, nargs="+", default=[1, 2], help="coordinator counts (default 1 2)"
    )
    ap.add_argument("--rounds", type=int, default=3, help="throughput rounds over the counts (default 3)")
    ap.add_argument("--budget", type=float, default=60.0, help="budget of each planning job (default 60 s)")
    ap.add_argument(
        "--store-jobs", type=int, default=400, help="jobs per store for the overhead (default 400)"
    )
    ap.add_argument("--repeats", type=int, default=3, help="failover repeats (default 3)")
    ap.add_argument("--lease-s", type=float, default=10.0, help="coordinators' lease (default 10 s)")
    ap.add_argument("--job-s", type=float, default=15.0, help="length of the failover job (default 15 s)")
    ap.add_argument("--write", action="store_true", help="also write bench/results/coordinators.{md,json}")
    args = ap.parse_args(argv)
    if not 1 <= args.jobs <= 150:
        ap.error("--jobs: 1 to 150 (one listing page holds a batch and its warm-ups)")
    from bench.pgcluster import running_cluster

    result: dict[str, Any] = {"lease_s": args.lease_s, "job_s": args.job_s, "machine": report.machine()}
    with running_cluster(durable=True) as cluster:
        if "store" in args.parts:
            result["store"] = store_overhead(cluster, jobs=args.store_jobs)
        if "failover" in args.parts:
            result["failover"] = failover(
                cluster, repeats=args.repeats, lease_s=args.lease_s, job_s=args.job_s
            )
        if "throughput" in args.parts:
            result["throughput"] = throughput(
                cluster,
                jobs=args.jobs,
                workers=args.workers,
                counts=args.coordinators,
                budget_s=args.budget,
                rounds=args.rounds,
            )
    command = "etamp bench coordinators " + " ".join(argv if argv is not None else sys.argv[1:])
    text = render(result, command.strip()) + "\n"
    if args.write:
        report.write_table(RESULTS, "coordinators", text, {"command": command.strip(), **result})
    else:
        print(text)
    return 0
