"""``etamp bench skeletons``: wall time of the whole skeleton stage (expansion, top-k, retracing), k=50.

Median of ``--repeats`` runs per row, printed as a markdown table (``--out FILE`` also writes it).
Rows: transport 1/2/3, cook 3/5, regrasp 1 (the paper's tasks). Times are for this machine; compare rows
and planners within one run, not across machines.

``--against SRC`` compares this checkout with another source tree of the project (e.g. ``git archive main |
tar -x -C /tmp/main``): each run is a fresh process of either tree (the two alternate, ABBA, so both see
the same load), timed from parsing to the last skeleton (imports excluded), and the table gives the
ratios this / SRC of the medians, for the wall time and apart for the CPU of the Python process and of
the planners' subprocesses.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from bench import report

HERE = Path(__file__).resolve().parents[1]

ROWS: list[tuple[str, int]] = [
    ("transport", 1),
    ("transport", 2),
    ("transport", 3),
    ("cook", 3),
    ("cook", 5),
    ("regrasp", 1),
]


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
    return {
        "task": f"{family} {bodies}",
        "wall": statistics.median(walls),
        "min": min(walls),
        "cpu": statistics.median(cpus),
        **med,
        "skeletons": len(result.skeletons) if result.status != "timeout" else "timeout",
        "level": result.level,
        "status": result.status,
        "objects": result.stats.get("objects", 0),
    }


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the planners): on a shared machine this
    is steadier than wall time, which also counts waiting for a core."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def table(rows: list[dict], planner: str, k: int, repeats: int) -> str:
    head = (
        f"Skeleton stage, k={k}, planner={planner}, median of {repeats} "
        f"({platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
        f"Python {platform.python_version()})\n\n"
    )
    timed = ("wall", "min", "cpu", "expansion", "topk", "retrace")
    cells = [
        [r["task"], *(f"{r[k]:.3f}" for k in timed), r["skeletons"], r["level"], r["objects"]] for r in rows
    ]
    header = ["task", "wall (s)", "min wall (s)", "CPU (s)", "expansion (s)", "top-k (s)", "retrace (s)"]
    return (
        head + report.markdown_table([*header, "skeletons", "level", "objects"], cells, "lrrrrrrrrr") + "\n"
    )


_ONE_RUN = """
import json, resource, sys, time
def cpu(who):
    a = resource.getrusage(who)
    return a.ru_utime + a.ru_stime
from domains.symbolic import symbolic_task
from services.planner.skeletons import top_k_skeletons
family, bodies, k = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
planner, timeout = sys.argv[4], float(sys.argv[5])
s0, c0, t0 = cpu(resource.RUSAGE_SELF), cpu(resource.RUSAGE_CHILDREN), time.perf_counter()
r = top_k_skeletons(symbolic_task(family, bodies), k, planner=planner, timeout_s=timeout)
own, children = cpu(resource.RUSAGE_SELF) - s0, cpu(resource.RUSAGE_CHILDREN) - c0
print(json.dumps({"wall": time.perf_counter() - t0, "cpu": own + children, "own": own, "children": children,
                  "status": r.status, "costs": [s.cost for s in r.skeletons]}))
"""


def _run_in(tree: Path, family: str, bodies: int, k: int, planner: str, timeout_s: float) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.run(
        [sys.executable, "-c", _ONE_RUN, family, str(bodies), str(k), planner, str(timeout_s)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s + 120,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"{tree}: {family} {bodies} failed: {proc.stderr.strip()[-500:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def compare(
    rows: list[tuple[str, int]], against: Path, k: int, planner: str, repeats: int, timeout_s: float
) -> str:
    head = (
        f"Skeleton stage, this tree / {against}, k={k}, planner={planner}, median of {repeats} runs each, "
        f"alternating ABBA ({platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
        f"Python {platform.python_version()})\n\n"
        "Python: CPU of the process itself (parsing, expansion, grounding, retracing); planner: CPU of its "
        "subprocesses (translator, search), whose run time on one and the same input varies by 2x here.\n\n"
    )
    cells = []
    for family, bodies in rows:
        mine, other = [], []
        for i in range(repeats):  # ABBA: neither tree always runs first (after the other's memory use)
            order = ((HERE, mine), (against, other)) if i % 2 == 0 else ((against, other), (HERE, mine))
            for tree, runs in order:
                runs.append(_run_in(tree, family, bodies, k, planner, timeout_s))
        w = [statistics.median(r["wall"] for r in runs) for runs in (mine, other)]
        c = [statistics.median(r["own"] for r in runs) for runs in (mine, other)]
        p = [statistics.median(r["children"] for r in runs) for runs in (mine, other)]
        statuses = {r["status"] for r in (*mine, *other)}
        same = all(r["costs"] == other[0]["costs"] for r in (*mine, *other)) and statuses == {"ok"}
        note = "yes" if same else f"no ({', '.join(sorted(statuses))})"
        cells.append(
            [
                f"{family} {bodies}",
                *(f"{w[0]:.3f}", f"{w[1]:.3f}", report.ratio(w[0], w[1])),
                *(f"{c[0]:.3f}", f"{c[1]:.3f}", report.ratio(c[0], c[1])),
                *(f"{p[0]:.3f}", f"{p[1]:.3f}", report.ratio(p[0], max(p[1], 1e-9))),
                len(mine[-1]["costs"]),
                note,
            ]
        )
        print(" | ".join(map(str, cells[-1])), file=sys.stderr)  # progress: the row as it is measured
    header = [
        "task",
        "wall (s)",
        "wall, other (s)",
        "wall ratio",
        "Python CPU (s)",
        "other (s)",
        "Python ratio",
    ]
    header += ["planner CPU (s)", "other (s)", "planner ratio", "skeletons", "same costs"]
    return head + report.markdown_table(header, cells, "lrrrrrrrrrrl") + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="etamp bench skeletons", description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--planner", choices=("symk", "kstar", "both"), default="symk")
    parser.add_argument("--only", help="one row, e.g. 'transport 2'")
    parser.add_argument("--timeout", type=float, default=60.0, help="time limit per run in seconds")
    parser.add_argument("--out", type=Path, help="also write the table(s) to this markdown file")
    parser.add_argument(
        "--against", type=Path, metavar="SRC", help="another source tree to compare with (ratios)"
    )
    args = parser.parse_args(argv)
    rows = ROWS
    if args.only:
        fam, _, n = args.only.partition(" ")
        rows = [(fam, int(n or 1))]
    planners = ("symk", "kstar") if args.planner == "both" else (args.planner,)
    out = []
    if args.against is not None:
        if not (args.against / "services" / "planner").is_dir():
            print(
                f"etamp bench skeletons: error: {args.against} is not a source tree of this project",
                file=sys.stderr,
            )
            return 2
        for planner in planners:
            text = compare(rows, args.against.resolve(), args.k, planner, args.repeats, args.timeout)
            print(text)
            out.append(text)
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text("\n".join(out))
        return 0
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
