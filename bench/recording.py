"""``etamp bench recording``: what a job's Rerun recording costs.

1. Observer overhead per 10k tree events (node added / visit / backup / iteration in the mix a search
   produces), against a no-op observer.
2. Logging a plan (world + animated plan of a 5-action pick-and-place) and the recording's size.
3. The toy-domain search (2 bodies, fixed playout count) with and without the recording as observer:
   median wall time of each and their ratio, plus the recording's size. The toy's streams are pure Python
   (about 20k playouts/s), so this is the worst case for the observer.
4. Real tasks (``--tasks transport-2,cook-3``: top-50 skeletons, pybullet streams in-process, seed 1):
   the search without a recording against the search with the recording as observer, and against the
   whole recording of the job (world, skeletons, observer, plan animation, close).

Run: ``python -m services.cli bench recording [--repeats 5] [--iterations 3000] [--tasks ...]
[--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from services.recording import JobRecording


class _NoOp:
    """The cheapest observer: what the search pays for calling anything at all."""

    def on_node_added(self, node_id, parent_id, kind, label):
        pass

    def on_visit(self, node_id, visits, value):
        pass

    def on_backup(self, node_id, visits, value):
        pass

    def on_iteration(self, iteration, stats):
        pass


def _events(observer: Any, n: int) -> float:
    """Feed ``n`` events: per playout one new node, 4 visits, 4 backups, one iteration (10 events)."""
    stats = {"iterations": 0, "tree_nodes": 0, "evaluations": 0}
    t = time.perf_counter()
    for it in range(n // 10):
        node = it  # one new node per playout, a binary tree
        observer.on_node_added(node, None if node == 0 else node // 2, "decision", f"sample-pose #{node}")
        for d in range(4):
            observer.on_visit(node >> d, it, 0.5)
        for d in range(4):
            observer.on_backup(node >> d, it + 1, 0.5)
        stats["iterations"] = it
        stats["tree_nodes"] = node + 1
        observer.on_iteration(it, stats)
    return time.perf_counter() - t


def observer_overhead(tmp: Path, events: int) -> dict[str, float]:
    bare = min(_events(_NoOp(), events) for _ in range(3))
    rec = JobRecording(tmp / "events.rrd", "bench-events")
    with_rec = _events(rec, events)
    t = time.perf_counter()
    rec.close()
    close_s = time.perf_counter() - t
    return {
        "events": events,
        "noop_us_per_10k": bare / events * 1e4 * 1e6,
        "recording_ms_per_10k": with_rec / events * 1e4 * 1e3,
        "close_s": close_s,
        "size_kb": (tmp / "events.rrd").stat().st_size / 1024,
        "nodes": events // 10,
    }


def plan_logging(tmp: Path) -> dict[str, float]:
    from domains.pybullet.sample_plan import plan_file, scene

    plan = plan_file()
    out = {}
    for label in ("first", "second"):  # the first pays for parsing the meshes (cached per process)
        path = tmp / f"plan-{label}.rrd"
        rec = JobRecording(path, f"bench-plan-{label}")
        t = time.perf_counter()
        rec.world(scene())
        rec.wait()  # world() returns at once; the logging runs on the recording's thread
        t_world = time.perf_counter() - t
        t = time.perf_counter()
        rec.plan(plan)
        rec.wait()
        t_plan = time.perf_counter() - t
        rec.close()
        out[f"world_s_{label}"] = t_world
        out[f"plan_s_{label}"] = t_plan
        out["size_kb"] = path.stat().st_size / 1024
    return out


def _toy_search(iterations: int, observer: Any) -> tuple[float, Any]:
    from domains.toy.in_process import toy
    from domains.toy.skeletons import two_body_skeletons
    from services.planner.search import Search, SearchConfig

    _world, model, ev = toy(2)
    with ev:
        config = SearchConfig(budget_s=120, seed=1, stop="budget", max_iterations=iterations)
        t, c = time.perf_counter(), time.process_time()
        result = Search(two_body_skeletons(), model, ev, config, observer).run()
        if isinstance(observer, JobRecording):
            observer.close()  # the footer and the last snapshot are part of the cost
        return time.perf_counter() - t, time.process_time() - c, result


def toy_search(tmp: Path, iterations: int, repeats: int) -> dict[str, float]:
    """Wall and CPU time (all threads of the process: the SDK's encoder and file writer included).
    The CPU figure is the steadier one on a shared machine."""
    runs: dict[str, list[tuple[float, float]]] = {"without": [], "noop": [], "with": []}
    sizes, nodes = [], 0
    for r in range(repeats):  # interleaved so that machine noise hits all three alike
        runs["without"].append(_toy_search(iterations, None)[:2])
        runs["noop"].append(_toy_search(iterations, _NoOp())[:2])
        path = tmp / f"toy-{r}.rrd"
        wall, cpu, result = _toy_search(iterations, JobRecording(path, f"bench-toy-{r}"))
        runs["with"].append((wall, cpu))
        sizes.append(path.stat().st_size / 1024)
        nodes = result.stats["tree_nodes"]
    out: dict[str, float] = {
        "iterations": iterations,
        "tree_nodes": nodes,
        "size_kb": statistics.median(sizes),
    }
    for name, values in runs.items():
        out[f"wall_s_{name}"] = statistics.median(v[0] for v in values)
        out[f"cpu_s_{name}"] = statistics.median(v[1] for v in values)
    for kind in ("wall", "cpu"):
        out[f"{kind}_ratio"] = out[f"{kind}_s_with"] / out[f"{kind}_s_without"]
        out[f"{kind}_ratio_vs_noop"] = out[f"{kind}_s_with"] / out[f"{kind}_s_noop"]
    return out


def _real_setup(family: str, bodies: int) -> tuple[Any, list[Any], float]:
    from domains.registry import make_scene
    from domains.symbolic import symbolic_task
    from services.planner.skeletons import top_k_skeletons

    t = time.perf_counter()
    result = top_k_skeletons(symbolic_task(family, bodies), k=50)
    elapsed = time.perf_counter() - t
    if result.status != "ok":
        raise RuntimeError(f"{family}-{bodies}: no skeletons ({result.message})")
    return make_scene(family, bodies, 1), list(result.skeletons), elapsed


def _real_run(scene: Any, skeletons: list[Any], record: Path | None) -> dict[str, float]:
    """One real search (pybullet streams in-process, seed 1, first plan). With ``record``, the job's
    recording verbs too: world, skeletons, the observer, the plan and close (which waits for the plan)."""
    from domains.plan_file import build_plan_file
    from domains.pybullet.backend import PybulletBackend
    from domains.registry import make_model
    from domains.scene import scene_to_json
    from services.planner.in_process import InProcessEvaluator
    from services.planner.search import Search, SearchConfig

    backend = PybulletBackend()
    world = backend.build_world(scene_to_json(scene))
    model = make_model(scene)
    try:
        with InProcessEvaluator(lambda r: backend.evaluate(world, r)) as ev:
            t, c = time.perf_counter(), time.process_time()
            rec = JobRecording(record, record.stem) if record else None
            if rec:
                rec.world(scene)
                rec.skeletons(skeletons)
            result = Search(skeletons, model, ev, SearchConfig(budget_s=60, seed=1), rec).run()
            search_wall, search_cpu = time.perf_counter() - t, time.process_time() - c
            if result.status != "succeeded":
                raise RuntimeError(f"{scene.family}: the search failed ({result.reason})")
            plan = build_plan_file(scene, result.plan.actions, cost=result.cost)
            if rec:
                rec.plan(plan)
                rec.close()
            return {
                "search_wall": search_wall,
                "search_cpu": search_cpu,
                "wall": time.perf_counter() - t,
                "cpu": time.process_time() - c,
                "nodes": result.stats["tree_nodes"],
                "actions": len(plan.actions),
            }
    finally:
        backend.close_world(world)


def real_search(tmp: Path, family: str, bodies: int, repeats: int) -> dict[str, Any]:
    """Median search time without a recording; with it, the search alone and the whole job's share."""
    scene, skeletons, skeleton_s = _real_setup(family, bodies)
    without, with_rec, sizes = [], [], []
    for r in range(repeats):
        without.append(_real_run(scene, skeletons, None))
        path = tmp / f"{family}{bodies}-{r}.rrd"
        with_rec.append(_real_run(scene, skeletons, path))
        sizes.append(path.stat().st_size / 1024)
    med = lambda runs, key: statistics.median(x[key] for x in runs)  # noqa: E731
    out: dict[str, Any] = {
        "task": f"{family}-{bodies}",
        "nodes": with_rec[0]["nodes"],
        "actions": with_rec[0]["actions"],
        "size_kb": statistics.median(sizes),
        "skeleton_wall_s": skeleton_s,
    }
    for kind in ("wall", "cpu"):
        base = med(without, f"search_{kind}")
        out[f"{kind}_s_without"] = base
        out[f"{kind}_s_search_with"] = med(with_rec, f"search_{kind}")
        out[f"{kind}_s_job_with"] = med(with_rec, kind)
        out[f"{kind}_ratio_search"] = out[f"{kind}_s_search_with"] / base
        out[f"{kind}_ratio_job"] = out[f"{kind}_s_job_with"] / base
    # planning time as a job sees it: the skeleton stage (SymK, a subprocess: its wall time, the same work
    # with and without a recording, measured once) plus the search's CPU time (single-threaded, so its wall
    # time on an idle machine; the CPU figure does not drift with the load of a shared machine)
    out["planning_ratio"] = (skeleton_s + out["cpu_s_job_with"]) / (skeleton_s + out["cpu_s_without"])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="etamp bench recording", description=__doc__.splitlines()[0])
    parser.add_argument("--events", type=int, default=100_000, help="tree events for the overhead figure")
    parser.add_argument("--iterations", type=int, default=3000, help="playouts per toy search")
    parser.add_argument("--repeats", type=int, default=5, help="toy searches with and without the recording")
    parser.add_argument(
        "--tasks",
        default="transport-2,cook-3",
        help="real tasks (pybullet streams), comma-separated; '' for none",
    )
    parser.add_argument("--json", type=Path, help="also write the figures as JSON here")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="etamp-bench-rec-") as d:
        tmp = Path(d)
        figures = {
            "observer": observer_overhead(tmp, args.events),
            "plan": plan_logging(tmp),
            "toy_search": toy_search(tmp, args.iterations, args.repeats),
            "real": [
                real_search(tmp, t.rsplit("-", 1)[0], int(t.rsplit("-", 1)[1]), args.repeats)
                for t in args.tasks.split(",")
                if t
            ],
        }
    o, p, s = figures["observer"], figures["plan"], figures["toy_search"]
    print(
        f"observer   {o['recording_ms_per_10k']:.1f} ms per 10k tree events (no-op observer: "
        f"{o['noop_us_per_10k']:.0f} us); {o['nodes']} nodes -> {o['size_kb']:.0f} KiB, "
        f"close {o['close_s'] * 1e3:.0f} ms"
    )
    print(
        f"plan       world {p['world_s_first']:.2f} s first / {p['world_s_second']:.2f} s cached meshes; "
        f"plan {p['plan_s_second'] * 1e3:.0f} ms; recording {p['size_kb']:.0f} KiB"
    )
    print(
        f"toy search {s['iterations']} playouts, {s['tree_nodes']} nodes, medians of {args.repeats}; "
        f"recording {s['size_kb']:.0f} KiB"
    )
    for kind in ("cpu", "wall"):
        print(
            f"  {kind:4s}  without observer {s[f'{kind}_s_without'] * 1e3:6.0f} ms   no-op observer "
            f"{s[f'{kind}_s_noop'] * 1e3:6.0f} ms   recording {s[f'{kind}_s_with'] * 1e3:6.0f} ms   ratio "
            f"{s[f'{kind}_ratio']:.2f} ({s[f'{kind}_ratio_vs_noop']:.2f} against the no-op)"
        )
    for r in figures["real"]:
        print(
            f"{r['task']:12s} {r['nodes']} nodes, {r['actions']} actions, medians of {args.repeats}; "
            f"recording {r['size_kb']:.0f} KiB; planning time (skeletons {r['skeleton_wall_s']:.2f} s + "
            f"search CPU) with / without the recording: {r['planning_ratio']:.2f}"
        )
        for kind in ("cpu", "wall"):
            print(
                f"  {kind:4s}  search without {r[f'{kind}_s_without'] * 1e3:6.0f} ms   "
                f"search with {r[f'{kind}_s_search_with'] * 1e3:6.0f} ms "
                f"(ratio {r[f'{kind}_ratio_search']:.2f})   "
                f"whole job's recording incl. plan and close {r[f'{kind}_s_job_with'] * 1e3:6.0f} ms "
                f"(ratio {r[f'{kind}_ratio_job']:.2f})"
            )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
