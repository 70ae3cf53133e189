"""``etamp bench dispatch``: how well the Zenoh worker pool spreads stream evaluations over processes.

1. Capacity: evaluations/s through the pool with the CPU-free 20 ms ``sleep`` stream for 1, 2, 4, 8 local
   worker processes (concurrency 1 each), and the speed-up against 1 worker (target >= 0.8 x N).
2. Overhead: the cost per evaluation of going through Zenoh against calling the backend in-process, both
   one at a time (round trip) and pipelined (the pool keeps 2 in flight per worker).
3. Memory: worker RSS idle and after building worlds (``--world-family`` picks the backend).
4. Real streams: a batch of transport / cook stream evaluations (IK and motions) in-process vs through
   the pool with 1 and 2 workers: the Zenoh overhead (target < 10%) and the 2-worker speed-up.

Medians over ``--repeats`` runs; this machine is shared, so read the ratios, not the absolute numbers.

``--against SRC`` compares the pool of this checkout with another source tree of the project (e.g.
``git archive main | tar -x -C /tmp/main``): the overhead and capacity rows run in fresh processes of
either tree, alternating ABBA so both see the same load, and the table gives the ratios this / SRC.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from domains.backends import get_backend
from services.bus.pool import PoolError
from services.coordinator.local_workers import embedded_pool
from services.planner.evaluation import EvalRequest

HERE = Path(__file__).resolve().parents[1]
RESULTS = HERE / "bench" / "results"
SLEEP_SCENE = {"family": "sleep", "seed": 0}


def capacity(n_workers: int, evals_per_worker: int, ms: float, repeats: int) -> dict[str, Any]:
    """Throughput of ``n_workers`` processes on the ``ms`` sleep stream (median of ``repeats``)."""
    rates = []
    with embedded_pool(n_workers, f"bench-cap{n_workers}", request_timeout_s=60) as (pool, _):
        job = pool.bind_job("bench", SLEEP_SCENE)
        _run(job, 2 * n_workers, ms)  # warm: every worker builds its world
        for _ in range(repeats):
            n = evals_per_worker * n_workers
            t0 = time.perf_counter()
            _run(job, n, ms)
            rates.append(n / (time.perf_counter() - t0))
        stats = pool.stats()
        job.close()
    rate = statistics.median(rates)
    return {
        "workers": n_workers,
        "evals_per_s": rate,
        "ideal_per_s": n_workers * 1000.0 / ms,
        "efficiency": rate / (n_workers * 1000.0 / ms),
        "redispatched": stats["redispatched"],
        "per_worker_completed": sorted(stats["per_worker_completed"].values()),
    }


def _run(job: Any, n: int, ms: float) -> None:
    futs = [job.submit(EvalRequest("sleep", (ms,), None, seed=i)) for i in range(n)]
    for f in futs:
        if not f.result(timeout=120).ok:
            raise RuntimeError("a sleep evaluation failed")


def overhead(n: int, repeats: int) -> dict[str, Any]:
    """Per-evaluation cost of the 0 ms stream: in-process vs one worker over Zenoh (sequential, pipelined)."""
    backend = get_backend("sleep")
    world = backend.build_world(SLEEP_SCENE)
    req = [EvalRequest("sleep", (0,), None, seed=i) for i in range(n)]
    direct = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for r in req:
            backend.evaluate(world, r)
        direct.append((time.perf_counter() - t0) / n)
    seq, piped = [], []
    with embedded_pool(1, "bench-ovh", request_timeout_s=60) as (pool, _):
        job = pool.bind_job("bench", SLEEP_SCENE)
        _run(job, 10, 0)
        for _ in range(repeats):
            t0 = time.perf_counter()
            for r in req:
                job.submit(r).result(timeout=30)
            seq.append((time.perf_counter() - t0) / n)
            t0 = time.perf_counter()
            _run(job, n, 0)
            piped.append((time.perf_counter() - t0) / n)
        job.close()
    d, s, p = (statistics.median(x) for x in (direct, seq, piped))
    return {
        "direct_us": d * 1e6,
        "zenoh_round_trip_us": s * 1e6,
        "zenoh_pipelined_us": p * 1e6,
        "overhead_round_trip_us": (s - d) * 1e6,
        "overhead_pipelined_us": (p - d) * 1e6,
    }


def memory(family: str, scenes: list[dict[str, Any]]) -> dict[str, Any]:
    """Worker RSS idle, then after building one world per scene (probed over the bus)."""
    with embedded_pool(1, "bench-mem", request_timeout_s=120) as (pool, workers):
        wid = workers.ids[0]
        idle = pool.probe(wid)["rss_mb"]
        rows = []
        for i, scene in enumerate(scenes):
            job = pool.bind_job(f"mem{i}", scene)
            # any stream triggers the build; a stream failure is fine, we only want the world
            with contextlib.suppress(PoolError):  # a backend that raises on an unknown stream still built it
                job.submit(EvalRequest("__build__", (), None, seed=0)).result(timeout=120)
            rows.append(pool.probe(wid)["rss_mb"])
    # the first world also pays for importing the backend (pybullet, OMPL); later ones are the world alone
    first = rows[0] - idle if rows else 0.0
    per_world = (rows[-1] - rows[0]) / (len(rows) - 1) if len(rows) > 1 else first
    return {
        "family": family,
        "idle_rss_mb": idle,
        "rss_after_worlds_mb": rows,
        "first_world_mb": first,
        "per_world_mb": per_world,
    }


def _scenes(family: str, count: int) -> list[dict[str, Any]]:
    if family == "sleep":
        return [{"family": "sleep", "seed": i} for i in range(count)]
    from domains.registry import make_scene
    from domains.scene import scene_to_json

    return [scene_to_json(make_scene(family, bodies=2, seed=i)) for i in range(count)]


GOAL_REGION = {"transport": "region2", "cook": "sink"}


def real_workload(family: str, bodies: int, n_poses: int) -> tuple[dict[str, Any], list[EvalRequest]]:
    """A realistic batch of a family's streams: inverse kinematics at sampled goal poses, and motions
    from the initial configuration to the reachable ones (what a tree search sends most)."""
    from domains.registry import make_model, make_scene
    from domains.scene import scene_to_json

    scene = scene_to_json(make_scene(family, bodies=bodies, seed=0))
    state = make_model(scene).initial_state()
    backend = get_backend(family)
    world = backend.build_world(scene)
    try:
        grasp = backend.evaluate(world, EvalRequest("sample-grasp", ("body1",), state, seed=0)).outputs[0][0]
        poses = backend.evaluate(
            world, EvalRequest("sample-pose", ("body1", GOAL_REGION[family]), state, seed=0, samples=n_poses)
        ).outputs
        iks = [
            EvalRequest("inverse-kinematics", ("body1", p[0], grasp), state, seed=i)
            for i, p in enumerate(poses)
        ]
        reqs = list(iks)
        mobile = family == "cook"
        start = state["robot"][:3] if mobile else state["robot"]
        for r in iks:
            res = backend.evaluate(world, r)
            if res.ok:
                stream = "plan-base-motion" if mobile else "plan-free-motion"
                reqs.append(EvalRequest(stream, (start, res.outputs[0][0]), state, seed=r.seed))
    finally:
        backend.close_world(world)
    return scene, reqs


def real(family: str, bodies: int, n_poses: int, repeats: int) -> dict[str, Any]:
    """Wall time of a real stream batch: in-process (sequential) vs the pool with 1 and 2 workers.

    The three are interleaved within each repeat, so load from other processes hits them alike."""
    scene, reqs = real_workload(family, bodies, n_poses)
    backend = get_backend(family)
    world = backend.build_world(scene)
    times: dict[str, list[float]] = {"in_process_s": [], "pool1_s": [], "pool2_s": []}
    with (
        embedded_pool(1, "bench-real1", request_timeout_s=120) as (p1, _),
        embedded_pool(2, "bench-real2", request_timeout_s=120) as (p2, _),
    ):
        jobs = {"pool1_s": p1.bind_job("bench", scene), "pool2_s": p2.bind_job("bench", scene)}
        for job in jobs.values():  # warm: every worker builds its world
            for f in [job.submit(r) for r in reqs[:4]]:
                f.result(timeout=120)
        for _ in range(repeats):
            t0 = time.perf_counter()
            for r in reqs:
                backend.evaluate(world, r)
            times["in_process_s"].append(time.perf_counter() - t0)
            for name, job in jobs.items():
                t0 = time.perf_counter()
                for f in [job.submit(r) for r in reqs]:
                    f.result(timeout=120)
                times[name].append(time.perf_counter() - t0)
        for job in jobs.values():
            job.close()
    backend.close_world(world)
    row: dict[str, Any] = {
        "task": f"{family}-{bodies}",
        "evals": len(reqs),
        **{k: statistics.median(v) for k, v in times.items()},
    }
    row["overhead_1_worker"] = row["pool1_s"] / row["in_process_s"] - 1.0
    row["speedup_2_workers"] = row["pool1_s"] / row["pool2_s"]
    return row


@contextlib.contextmanager
def _router_deployment(secure: bool, certs: Path, n_workers: int, tag: str) -> Any:
    """A router in this process, ``n_workers`` worker processes and a pool, all clients of the router: plain
    TCP without authentication, or TLS with user/password authentication (the compose deployment)."""
    from services.bus.config import BusSecurity, free_port, router_config
    from services.bus.pool import connected_pool
    from services.coordinator.local_workers import LocalWorkers

    port = free_port()
    if secure:
        listen, endpoint = f"tls/127.0.0.1:{port}", f"tls/localhost:{port}"
        router_sec = BusSecurity(
            tls_cert=certs / "router.pem", tls_key=certs / "router.key", users_file=certs / "users.txt"
        )
        worker_sec = BusSecurity(
            tls_ca=certs / "ca.pem", user="worker", password=(certs / "worker.password").read_text().strip()
        )
        pool_sec = BusSecurity(
            tls_ca=certs / "ca.pem", user="api", password=(certs / "api.password").read_text().strip()
        )
    else:
        listen = endpoint = f"tcp/127.0.0.1:{port}"
        router_sec = worker_sec = pool_sec = BusSecurity()
    router = router_config([listen], security=router_sec).open()
    try:
        with (
            connected_pool([endpoint], tag, security=pool_sec, request_timeout_s=60) as pool,
            LocalWorkers(
                n_workers,
                endpoint,
                tag,
                pool=pool,
                mode="client",
                extra_args=worker_sec.worker_args(),
                env=worker_sec.worker_env(),
            ),
        ):
            yield pool
    finally:
        router.close()


def security_cost(n_workers: int, evals: int, ms: float, repeats: int) -> dict[str, Any]:
    """Plain vs authenticated (TLS + user/password) deployments through a router, interleaved per repeat:
    the 0 ms stream pipelined (the per-evaluation cost)
    and the ``ms`` stream on ``n_workers`` (throughput)."""
    import tempfile

    from services.bus.certs_cli import make_all

    times: dict[str, list[float]] = {
        "plain_0ms_s": [],
        "secure_0ms_s": [],
        "plain_sleep_s": [],
        "secure_sleep_s": [],
    }
    with tempfile.TemporaryDirectory(prefix="etamp-bench-certs-") as d, contextlib.ExitStack() as stack:
        certs = Path(d)
        make_all(certs, ["localhost", "127.0.0.1"], ["api", "worker"])
        jobs = {}
        for name in ("plain", "secure"):
            pool = stack.enter_context(
                _router_deployment(name == "secure", certs, n_workers, f"bench-sec-{name}")
            )
            jobs[name] = pool.bind_job("bench", SLEEP_SCENE)
            _run(jobs[name], 4 * n_workers, 0)  # warm: every worker builds its world
        for _ in range(repeats):
            for name, job in jobs.items():
                t0 = time.perf_counter()
                _run(job, evals, 0)
                times[f"{name}_0ms_s"].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                _run(job, 20 * n_workers, ms)
                times[f"{name}_sleep_s"].append(time.perf_counter() - t0)
    row: dict[str, Any] = {k: statistics.median(v) for k, v in times.items()}
    row["workers"], row["evals"], row["ms"] = n_workers, evals, ms
    row["per_eval_plain_us"] = row["plain_0ms_s"] / evals * 1e6
    row["per_eval_secure_us"] = row["secure_0ms_s"] / evals * 1e6
    row["cost_0ms"] = row["secure_0ms_s"] / row["plain_0ms_s"] - 1.0
    row["cost_sleep"] = row["secure_sleep_s"] / row["plain_sleep_s"] - 1.0
    return row


def security_main(args: argparse.Namespace) -> int:
    row = security_cost(args.security_workers, args.overhead_evals, args.ms, args.repeats)
    text = "\n".join(
        [
            "## Authenticated Zenoh (TLS + user/password) vs plain TCP, through a router, "
            f"median of {args.repeats}",
            "",
            table(
                [row],
                [
                    ("workers", "workers", "d"),
                    ("per_eval_plain_us", "plain us/eval (0 ms, pipelined)", ".0f"),
                    ("per_eval_secure_us", "secure us/eval", ".0f"),
                    ("cost_0ms", "cost (0 ms stream)", "+.1%"),
                    ("plain_sleep_s", f"plain s ({20 * row['workers']} x {args.ms:g} ms)", ".3f"),
                    ("secure_sleep_s", "secure s", ".3f"),
                    ("cost_sleep", f"cost ({args.ms:g} ms stream)", "+.1%"),
                ],
            ),
            "",
            "Target (issue 17): under +10% on the stream workload. Both deployments run in the same process, "
            "interleaved within each repeat.",
        ]
    )
    print(text)
    if args.write:
        RESULTS.mkdir(exist_ok=True)
        (RESULTS / "dispatch-security.md").write_text(text + "\n")
        (RESULTS / "dispatch-security.json").write_text(
            json.dumps({"security": row, "args": vars(args)}, indent=2) + "\n"
        )
    return 0 if row["cost_sleep"] < 0.10 else 1


_ONE_ROUND = """
import json, sys
from bench.dispatch import capacity, overhead
n_ovh, workers, evals, ms = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
print(json.dumps({"overhead": overhead(n_ovh, 1), "capacity": capacity(workers, evals, ms, 1)}))
"""


def _round_in(tree: Path, n_ovh: int, workers: int, evals: int, ms: float) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.run(
        [sys.executable, "-c", _ONE_ROUND, str(n_ovh), str(workers), str(evals), str(ms)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"{tree}: the dispatch round failed: {proc.stderr.strip()[-500:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def compare(against: Path, n_ovh: int, workers: int, evals: int, ms: float, repeats: int) -> dict[str, Any]:
    """The pool's per-evaluation overhead and its throughput here and in ``against``, ABBA, as ratios."""
    runs: dict[str, list[dict[str, Any]]] = {"this": [], "other": []}
    for i in range(repeats):  # neither tree always runs first
        order = (("this", HERE), ("other", against)) if i % 2 == 0 else (("other", against), ("this", HERE))
        for name, tree in order:
            runs[name].append(_round_in(tree, n_ovh, workers, evals, ms))
    keys = {
        "round trip us": ("overhead", "zenoh_round_trip_us"),
        "pipelined us": ("overhead", "zenoh_pipelined_us"),
        f"{workers} workers evals/s": ("capacity", "evals_per_s"),
    }
    rows = []
    for label, (part, key) in keys.items():
        mine, other = (statistics.median(r[part][key] for r in runs[n]) for n in ("this", "other"))
        rows.append({"measure": label, "this": mine, "other": other, "ratio": mine / other})
    return {
        "rows": rows,
        "runs": runs,
        "against": str(against),
        "repeats": repeats,
        "machine": platform.machine(),
        "cores": os.cpu_count(),
        "load": os.getloadavg()[0],
    }


def compare_text(result: dict[str, Any], n_ovh: int, workers: int, ms: float) -> str:
    head = (
        f"## The pool: this tree / {result['against']} (ABBA, median of {result['repeats']} fresh processes "
        f"each; {result['machine']}, {result['cores']} cores, load {result['load']:.1f})\n\n"
        f"Overhead: {n_ovh} evaluations of the 0 ms sleep stream on 1 worker; capacity: "
        f"{workers} workers on the {ms:g} ms sleep stream.\n"
    )
    return (
        head
        + "\n"
        + table(
            result["rows"],
            [
                ("measure", "measure", "s"),
                ("this", "this tree", ".1f"),
                ("other", "other tree", ".1f"),
                ("ratio", "ratio", ".2f"),
            ],
        )
    )


def table(rows: list[dict[str, Any]], cols: list[tuple[str, str, str]]) -> str:
    head = "| " + " | ".join(t for _, t, _ in cols) + " |"
    sep = "|" + "|".join("---:" for _ in cols) + "|"
    body = ["| " + " | ".join(format(r[k], f) for k, _, f in cols) + " |" for r in rows]
    return "\n".join([head, sep, *body])


def against_main(args: argparse.Namespace) -> int:
    src = args.against.resolve()
    if not (src / "services" / "bus" / "pool.py").is_file():
        print(
            f"etamp bench dispatch: error: {args.against} is not a source tree of this project",
            file=sys.stderr,
        )
        return 2
    workers = int(args.workers.split(",")[0])
    result = compare(src, args.overhead_evals, workers, args.evals_per_worker, args.ms, args.repeats)
    text = compare_text(result, args.overhead_evals, workers, args.ms)
    print(text)
    if args.write:
        RESULTS.mkdir(exist_ok=True)
        (RESULTS / "dispatch-against.md").write_text(text + "\n")
        (RESULTS / "dispatch-against.json").write_text(
            json.dumps({**result, "args": {**vars(args), "against": str(src)}}, indent=2, default=str) + "\n"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="etamp bench dispatch", description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2,4,8", help="worker counts (default 1,2,4,8)")
    ap.add_argument("--ms", type=float, default=20.0, help="sleep per evaluation in ms (default 20)")
    ap.add_argument("--evals-per-worker", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--overhead-evals", type=int, default=300)
    ap.add_argument(
        "--world-family", default="transport", help="backend for the memory rows (sleep, transport, cook)"
    )
    ap.add_argument("--worlds", type=int, default=3, help="worlds to build for the memory rows (default 3)")
    ap.add_argument(
        "--real",
        default="transport:2,cook:3",
        help="real stream batches FAMILY:BODIES,... ('' to skip; default transport:2,cook:3)",
    )
    ap.add_argument("--real-poses", type=int, default=24, help="goal poses per real batch (default 24)")
    ap.add_argument(
        "--security",
        action="store_true",
        help="only compare plain and authenticated (TLS + user/password) deployments through a router; "
        "--write writes bench/results/dispatch-security.{md,json}",
    )
    ap.add_argument(
        "--security-workers", type=int, default=2, help="worker processes for --security (default 2)"
    )
    ap.add_argument("--write", action="store_true", help="also write bench/results/dispatch.{md,json}")
    ap.add_argument(
        "--against",
        type=Path,
        metavar="SRC",
        help="only compare the pool's overhead and capacity with another source tree (ratios; first of "
        "--workers; --write writes bench/results/dispatch-against.{md,json})",
    )
    args = ap.parse_args(argv)
    if args.security:
        return security_main(args)
    if args.against is not None:
        return against_main(args)
    counts = [int(x) for x in args.workers.split(",") if x.strip()]

    cap = [capacity(n, args.evals_per_worker, args.ms, args.repeats) for n in counts]
    base = next(
        (r["evals_per_s"] for r in cap if r["workers"] == 1), cap[0]["evals_per_s"] / cap[0]["workers"]
    )
    for r in cap:
        r["speedup"] = r["evals_per_s"] / base
        r["target"] = 0.8 * r["workers"]
        r["meets"] = "yes" if r["speedup"] >= r["target"] else "NO"
    ovh = overhead(args.overhead_evals, args.repeats)
    mem = memory(args.world_family, _scenes(args.world_family, args.worlds))
    reals = [
        real(spec.split(":")[0], int(spec.split(":")[1]), args.real_poses, args.repeats)
        for spec in args.real.split(",")
        if spec.strip()
    ]
    for r in reals:  # the batch times are noisy here; the per-evaluation cost is the steadier estimate
        r["overhead_est"] = ovh["overhead_pipelined_us"] * 1e-6 * r["evals"] / r["in_process_s"]

    md = [
        f"## Dispatch capacity ({args.ms:g} ms sleep stream, concurrency 1 per worker, "
        f"median of {args.repeats})",
        "",
        table(
            cap,
            [
                ("workers", "workers", "d"),
                ("evals_per_s", "evals/s", ".1f"),
                ("ideal_per_s", "ideal", ".0f"),
                ("efficiency", "of ideal", ".2f"),
                ("speedup", "speed-up", ".2f"),
                ("target", "target", ".1f"),
                ("meets", "meets", "s"),
            ],
        ),
        "",
        "## Per-evaluation overhead (0 ms stream, 1 worker)",
        "",
        table(
            [ovh],
            [
                ("direct_us", "in-process us", ".1f"),
                ("zenoh_round_trip_us", "Zenoh one at a time us", ".0f"),
                ("zenoh_pipelined_us", "Zenoh pipelined us", ".0f"),
                ("overhead_round_trip_us", "overhead RT us", ".0f"),
                ("overhead_pipelined_us", "overhead pipelined us", ".0f"),
            ],
        ),
        "",
        f"## Worker memory ({mem['family']} worlds)",
        "",
        f"idle RSS {mem['idle_rss_mb']:.1f} MiB; after {len(mem['rss_after_worlds_mb'])} worlds: "
        f"{', '.join(f'{x:.1f}' for x in mem['rss_after_worlds_mb'])} MiB; first world (with the backend's "
        f"imports) +{mem['first_world_mb']:.1f} MiB; each further world +{mem['per_world_mb']:.1f} MiB",
    ]
    if reals:
        md += [
            "",
            f"## Real stream batches (IK at sampled goal poses + motions; median of {args.repeats})",
            "",
            table(
                reals,
                [
                    ("task", "task", "s"),
                    ("evals", "evals", "d"),
                    ("in_process_s", "in-process s", ".3f"),
                    ("pool1_s", "1 worker s", ".3f"),
                    ("pool2_s", "2 workers s", ".3f"),
                    ("overhead_1_worker", "Zenoh overhead (1 worker)", "+.1%"),
                    ("overhead_est", "overhead from per-eval cost", ".1%"),
                    ("speedup_2_workers", "speed-up 2 vs 1", ".2f"),
                ],
            ),
        ]
    text = "\n".join(md)
    print(text)
    if args.write:
        RESULTS.mkdir(exist_ok=True)
        (RESULTS / "dispatch.md").write_text(text + "\n")
        (RESULTS / "dispatch.json").write_text(
            json.dumps(
                {"capacity": cap, "overhead": ovh, "memory": mem, "real": reals, "args": vars(args)}, indent=2
            )
            + "\n"
        )
    return 0 if all(r["meets"] == "yes" for r in cap) else 1


if __name__ == "__main__":
    sys.exit(main())
