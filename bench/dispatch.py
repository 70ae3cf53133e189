"""``etamp bench dispatch``: how far one coordinator's worker pool carries a fleet of workers over Zenoh.

1. Fleet: ``--workers`` processes x ``--concurrency`` evaluation slots each (e.g. ``--workers 32
   --concurrency 8``: 256 slots on 2 cores, each slot a real evaluation over the real bus) on the CPU-free
   ``--ms`` sleep stream, run closed-loop as the tree search runs them (``bench/dispatch_round.py``): per row
   evaluations/s against the ideal, the coordinator's CPU per evaluation (its process's CPU time over the
   run), the workers' (and with ``--mode router`` the router's) CPU per evaluation, p50/p99 latency, the load
   average; the knee is the largest fleet still at 0.9 of ideal.
2. Overhead: the cost per evaluation of going through Zenoh against calling the backend in-process, one at a
   time (round trip) and all at once (pipelined), on one worker.
3. Memory: worker RSS idle and after building worlds (``--world-family`` picks the backend).
4. Real streams: a batch of transport / cook stream evaluations (IK and motions) in-process vs through
   the pool with 1 and 2 workers: the Zenoh overhead and the 2-worker speed-up.

Medians over ``--repeats`` runs; this machine is shared, so read the ratios, not the absolute numbers.

``--against SRC`` compares the pool of this checkout with another source tree of the project (e.g.
``git archive main | tar -x -C /tmp/main``): the same round script runs in fresh processes of either tree,
alternating ABBA so both see the same load, and the table gives the ratios this / SRC.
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

from bench import dispatch_round, report
from domains.backends import get_backend
from services.bus.pool import PoolError
from services.coordinator.local_workers import embedded_pool
from services.planner.evaluation import EvalRequest

HERE = Path(__file__).resolve().parents[1]
SLEEP_SCENE = dispatch_round.SLEEP_SCENE
KNEE = 0.9  # the share of ideal a fleet must keep to be below the knee


def _run(job: Any, n: int, ms: float) -> None:
    futs = [job.submit(EvalRequest("sleep", (ms,), None, seed=i)) for i in range(n)]
    for f in futs:
        if not f.result(timeout=120).ok:
            raise RuntimeError("a sleep evaluation failed")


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
            "Target (issues 17, 26): under +10% on the stream workload. Both deployments run in the same "
            f"process, interleaved within each repeat; {_machine()} at the end.",
        ]
    )
    _write(args, text + "\n", {"security": row, "args": vars(args), "load": os.getloadavg()})
    return 0 if row["cost_sleep"] < 0.10 else 1


def _round_in(tree: Path, spec: dict[str, Any]) -> dict[str, Any]:
    """One round of bench/dispatch_round.py against ``tree``'s pool, in a fresh process."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.run(
        [sys.executable, str(Path(dispatch_round.__file__)), json.dumps(spec)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"{tree}: the dispatch round failed: {proc.stderr.strip()[-800:]}")
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def _median_rows(rounds: list[dict[str, Any]]) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
    """The overhead and the fleet rows, each figure the median over the rounds."""
    overhead = None
    if rounds and "overhead" in rounds[0]:
        overhead = {k: statistics.median(r["overhead"][k] for r in rounds) for k in rounds[0]["overhead"]}
    fleet = []
    for i, first in enumerate(rounds[0]["fleet"] if rounds else []):
        rows = [r["fleet"][i] for r in rounds]
        row = dict(first)
        for k, v in first.items():
            if isinstance(v, float):
                values = [r[k] for r in rows if r[k] is not None]
                row[k] = statistics.median(values) if values else None
        row["loads"] = [round(r["load_before"], 1) for r in rows]
        fleet.append(row)
    return overhead, fleet


def knee(fleet: list[dict[str, Any]]) -> str:
    """Where the pool stops keeping up: the largest fleet at KNEE of ideal, and the first below it."""
    rows = sorted(fleet, key=lambda r: (r["slots"], r["workers"]))
    above = [r for r in rows if r["efficiency"] >= KNEE]
    below = [r for r in rows if r["efficiency"] < KNEE]
    name = lambda r: f"{r['workers']} x {r['concurrency']} ({r['slots']} slots, {r['efficiency']:.2f})"  # noqa: E731
    if not below:
        return f"no knee up to {name(rows[-1])}: every fleet at {KNEE} of ideal or better" if rows else "-"
    if not above:
        return f"below {KNEE} of ideal already at {name(below[0])}"
    return f"last at {KNEE} of ideal: {name(above[-1])}; first below: {name(below[0])}"


FLEET_COLS = [
    ("workers", "workers", "d"),
    ("concurrency", "x slots", "d"),
    ("slots", "slots", "d"),
    ("evals_per_s", "evals/s", ".0f"),
    ("ideal_per_s", "ideal", ".0f"),
    ("efficiency", "of ideal", ".2f"),
    ("coordinator_us", "coordinator CPU us/eval", ".0f"),
    ("workers_us", "workers CPU us/eval", ".0f"),
    ("p50_ms", "p50 ms", ".1f"),
    ("p99_ms", "p99 ms", ".1f"),
]
OVERHEAD_COLS = [
    ("direct_us", "in-process us", ".1f"),
    ("zenoh_round_trip_us", "Zenoh one at a time us", ".0f"),
    ("zenoh_pipelined_us", "Zenoh pipelined us", ".0f"),
    ("overhead_round_trip_us", "overhead RT us", ".0f"),
    ("overhead_pipelined_us", "overhead pipelined us", ".0f"),
    ("pipelined_coordinator_us", "coordinator CPU us/eval (pipelined)", ".0f"),
]


table = report.columns_table


def _write(args: argparse.Namespace, text: str, data: dict[str, Any]) -> None:
    """With ``--write``: ``NAME.md`` and ``NAME.json`` in ``--out`` (default today's results folder, via
    report.write_table, which prints the table); else the table on stdout."""
    if args.write:
        report.write_table(args.out, args.name, text, data)
    else:
        print(text)


def _spec(args: argparse.Namespace) -> dict[str, Any]:
    counts = [int(x) for x in args.workers.split(",") if x.strip()]
    concurrencies = [int(x) for x in args.concurrency.split(",") if x.strip()]
    return {
        "overhead_evals": args.overhead_evals,
        "fleet": [[n, c] for c in concurrencies for n in counts],
        "evals_per_slot": args.evals_per_worker,
        "ms": args.ms,
        "mode": args.mode,
    }


def _machine() -> str:
    load = os.getloadavg()
    loads = " / ".join(f"{x:.1f}" for x in load)
    return f"{platform.machine()}, {os.cpu_count()} cores, load average {loads}"


def against_main(args: argparse.Namespace) -> int:
    src = args.against.resolve()
    if not (src / "services" / "bus" / "pool.py").is_file():
        print(
            f"etamp bench dispatch: error: {args.against} is not a source tree of this project",
            file=sys.stderr,
        )
        return 2
    spec = _spec(args)
    runs: dict[str, list[dict[str, Any]]] = {"this": [], "other": []}
    for i in range(args.repeats):  # neither tree always runs first
        order = (("this", HERE), ("other", src)) if i % 2 == 0 else (("other", src), ("this", HERE))
        for name, tree in order:
            runs[name].append(_round_in(tree, spec))
    mine_ovh, mine = _median_rows(runs["this"])
    other_ovh, other = _median_rows(runs["other"])
    rows = []
    for a, b in zip(mine, other, strict=True):
        label = f"{a['workers']} x {a['concurrency']}"
        for key, what in (
            ("efficiency", "of ideal"),
            ("coordinator_us", "coordinator CPU us/eval"),
            ("p50_ms", "p50 ms"),
            ("p99_ms", "p99 ms"),
        ):
            rows.append(
                {"measure": f"{label}: {what}", "this": a[key], "other": b[key], "ratio": a[key] / b[key]}
            )
    if mine_ovh and other_ovh:
        for key, what in (
            ("overhead_round_trip_us", "overhead one at a time us"),
            ("overhead_pipelined_us", "overhead pipelined us"),
            ("pipelined_coordinator_us", "coordinator CPU us/eval, pipelined"),
        ):
            rows.append(
                {
                    "measure": what,
                    "this": mine_ovh[key],
                    "other": other_ovh[key],
                    "ratio": mine_ovh[key] / other_ovh[key],
                }
            )
    text = "\n".join(
        [
            f"## The pool: this tree / {src} (ABBA, median of {args.repeats} fresh processes each; "
            f"{_machine()} at the end)",
            "",
            f"Fleets on the {args.ms:g} ms sleep stream ({args.mode}), {args.evals_per_worker} evaluations "
            f"per slot, closed loop; overhead: {args.overhead_evals} evaluations of the 0 ms stream on one "
            "worker.",
            "",
            table(
                rows,
                [
                    ("measure", "measure", "s"),
                    ("this", "this tree", ".2f"),
                    ("other", "other tree", ".2f"),
                    ("ratio", "ratio", ".2f"),
                ],
            ),
            "",
            "### This tree",
            "",
            table(mine, [*FLEET_COLS, ("loads", "load per round", "")]),
            "",
            "### The other tree",
            "",
            table(other, [*FLEET_COLS, ("loads", "load per round", "")]),
            "",
        ]
    )
    _write(args, text, {"runs": runs, "args": {**vars(args), "against": str(src)}})
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="etamp bench dispatch", description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2,4,8", help="worker process counts (default 1,2,4,8)")
    ap.add_argument(
        "--concurrency",
        default="1",
        help="evaluation slots per worker process, one thread each (default 1; several: each with every "
        "--workers count)",
    )
    ap.add_argument("--ms", type=float, default=20.0, help="sleep per evaluation in ms (default 20)")
    ap.add_argument(
        "--evals-per-worker",
        "--evals-per-slot",
        dest="evals_per_worker",
        type=int,
        default=100,
        help="evaluations per slot in a fleet row (default 100)",
    )
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--overhead-evals", type=int, default=300)
    ap.add_argument(
        "--mode",
        choices=("peer", "router"),
        default="peer",
        help="the fleets on the embedded loopback peer (default) or through an `etamp router` process",
    )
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
        help="only compare plain and authenticated (TLS + user/password) deployments through a router",
    )
    ap.add_argument(
        "--security-workers", type=int, default=2, help="worker processes for --security (default 2)"
    )
    ap.add_argument("--write", action="store_true", help="also write NAME.md and NAME.json to --out")
    ap.add_argument("--out", type=Path, help="folder for --write (default bench/results/<today>)")
    ap.add_argument(
        "--name", default=None, help="file name for --write (default dispatch, dispatch-security, ...)"
    )
    ap.add_argument(
        "--against",
        type=Path,
        metavar="SRC",
        help="only compare the fleets and the overhead with another source tree (ABBA, ratios)",
    )
    args = ap.parse_args(argv)
    if args.name is None:
        args.name = (
            "dispatch-security" if args.security else ("dispatch-against" if args.against else "dispatch")
        )
    if args.security:
        return security_main(args)
    if args.against is not None:
        return against_main(args)

    rounds = [dispatch_round.main(_spec(args)) for _ in range(args.repeats)]
    ovh, fleet = _median_rows(rounds)
    assert ovh is not None
    mem = memory(args.world_family, _scenes(args.world_family, args.worlds))
    reals = [
        real(spec.split(":")[0], int(spec.split(":")[1]), args.real_poses, args.repeats)
        for spec in args.real.split(",")
        if spec.strip()
    ]
    for r in reals:  # the batch times are noisy here; the per-evaluation cost is the steadier estimate
        r["overhead_est"] = ovh["overhead_pipelined_us"] * 1e-6 * r["evals"] / r["in_process_s"]

    md = [
        f"## Fleets ({args.ms:g} ms sleep stream, {args.mode}, closed loop, median of {args.repeats}; "
        f"{_machine()} at the end)",
        "",
        table(
            fleet, [*FLEET_COLS, ("router_us", "router CPU us/eval", ".0f"), ("loads", "load per round", "")]
        ),
        "",
        f"Knee: {knee(fleet)}.",
        "",
        "## Per-evaluation overhead (0 ms stream, 1 worker)",
        "",
        table([ovh], OVERHEAD_COLS),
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
    data = {"rounds": rounds, "fleet": fleet, "overhead": ovh, "memory": mem, "real": reals}
    _write(args, "\n".join(md) + "\n", {**data, "args": vars(args)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
