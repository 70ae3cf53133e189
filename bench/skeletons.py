"""``etamp bench skeletons``: wall time of the whole skeleton stage (expansion, top-k, retracing), k=50.

Median of ``--repeats`` runs per row, printed as a markdown table (``--out FILE`` also writes it).
Rows: transport 1/2/3, cook 3/5, regrasp 1 (the paper's tasks). Times are for this machine; compare rows
and planners within one run, not across machines.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

ROWS: list[tuple[str, int]] = [("transport", 1), ("transport", 2), ("transport", 3), ("cook", 3), ("cook", 5), ("regrasp", 1)]


def measure(family: str, bodies: int, k: int, planner: str, repeats: int, timeout_s: float = 60.0) -> dict:
    from domains.symbolic import symbolic_task
    from services.planner.skeletons import top_k_skeletons

    walls, cpus, stages, result = [], [], [], None
    for _ in range(repeats):
        c0 = _cpu()
        start = time.perf_counter()
        task = symbolic_task(family, bodies)  # parsing is part of the stage a job pays for
        result = top_k_skeletons(task, k, planner=planner, timeout_s=timeout_s)
        walls.append(time.perf_counter() - start)
        cpus.append(_cpu() - c0)
        stages.append(result.timings)
    assert result is not None
    med = {s: statistics.median(t[s] for t in stages) for s in ("expansion", "topk", "retrace")}
    return {"task": f"{family} {bodies}", "wall": statistics.median(walls), "min": min(walls),
            "cpu": statistics.median(cpus), **med,
            "skeletons": len(result.skeletons) if result.status != "timeout" else "timeout",
            "level": result.level, "status": result.status,
            "objects": result.stats.get("objects", 0)}


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the planners): on a shared machine this
    is steadier than wall time, which also counts waiting for a core."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def table(rows: list[dict], planner: str, k: int, repeats: int) -> str:
    head = (f"Skeleton stage, k={k}, planner={planner}, median of {repeats} "
            f"({platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
            f"Python {platform.python_version()})\n\n"
            "| task | wall (s) | min wall (s) | CPU (s) | expansion (s) | top-k (s) | retrace (s) | skeletons | level | objects |\n"
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    lines = [f"| {r['task']} | {r['wall']:.3f} | {r['min']:.3f} | {r['cpu']:.3f} | {r['expansion']:.3f} | {r['topk']:.3f} | "
             f"{r['retrace']:.3f} | {r['skeletons']} | {r['level']} | {r['objects']} |" for r in rows]
    return head + "\n" + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="etamp bench skeletons", description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--planner", choices=("symk", "kstar", "both"), default="symk")
    parser.add_argument("--only", help="one row, e.g. 'transport 2'")
    parser.add_argument("--timeout", type=float, default=60.0, help="time limit per run in seconds")
    parser.add_argument("--out", type=Path, help="also write the table(s) to this markdown file")
    args = parser.parse_args(argv)
    rows = ROWS
    if args.only:
        fam, _, n = args.only.partition(" ")
        rows = [(fam, int(n or 1))]
    planners = ("symk", "kstar") if args.planner == "both" else (args.planner,)
    out = []
    for planner in planners:
        measured = [measure(f, n, args.k, planner, args.repeats, args.timeout) for f, n in rows]
        text = table(measured, planner, args.k, args.repeats)
        print(text)
        sys.stdout.flush()
        out.append(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
