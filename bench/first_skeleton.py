"""``etamp bench first_skeleton``: how long a job waits before its search starts (the first skeleton).

Each run is a fresh process that parses the family's task and asks a skeleton producer for its first
skeleton (expansion to the planning level, grounding, one greedy plan, retracing): the time from parsing
to that batch, and the CPU of the process and of the planner's subprocesses. Median of ``--repeats``
runs per row. ``--against SRC`` also runs another source tree of the project (e.g. ``git archive main |
tar -x -C /tmp/main``), alternating ABBA so both see the same load, and gives the ratios this / SRC.
Target (issue 12): under 1 s on every row. Writes ``first_skeleton.md`` and ``.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

from bench import report

HERE = Path(__file__).resolve().parents[1]
ROWS = ["transport-4", "transport-6", "cook-5", "cook-6", "cook-7", "cook-8", "regrasp-1"]
TARGET_S = 1.0

_ONE_RUN = """
import json, resource, sys, time
def cpu(who):
    a = resource.getrusage(who)
    return a.ru_utime + a.ru_stime
from domains.symbolic import symbolic_task
from services.planner.skeletons.producer import SkeletonProducer
family, bodies = sys.argv[1], int(sys.argv[2])
s0, c0, t0 = cpu(resource.RUSAGE_SELF), cpu(resource.RUSAGE_CHILDREN), time.perf_counter()
producer = SkeletonProducer(symbolic_task(family, bodies), k=50, budget_s=60.0).start()
batch = producer.take(producer.request("first"), timeout=60.0)
wall = time.perf_counter() - t0
own, children = cpu(resource.RUSAGE_SELF) - s0, cpu(resource.RUSAGE_CHILDREN) - c0
producer.close()
print(json.dumps({"wall": wall, "own": own, "children": children,
                  "status": batch.status if batch else "timeout",
                  "steps": [len(sk.actions) for sk in batch.skeletons] if batch else []}))
"""


def run_in(tree: Path, task: str) -> dict[str, Any]:
    family, _, n = task.partition("-")
    proc = subprocess.run(
        [sys.executable, "-c", _ONE_RUN, family, n or "1"],
        cwd=tree,
        env={**os.environ, "PYTHONPATH": str(tree)},
        capture_output=True,
        text=True,
        timeout=180,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"{tree}: {task} failed: {proc.stderr.strip()[-500:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _median(runs: list[dict[str, Any]], field: str) -> float:
    return statistics.median(r[field] for r in runs)


def measure(rows: list[str], repeats: int, against: Path | None) -> list[dict[str, Any]]:
    out = []
    for task in rows:
        mine: list[dict[str, Any]] = []
        other: list[dict[str, Any]] = []
        for i in range(repeats):  # ABBA: neither tree always runs first
            order = [(HERE, mine), (against, other)] if i % 2 == 0 else [(against, other), (HERE, mine)]
            for tree, runs in order:
                if tree is not None:
                    runs.append(run_in(tree, task))
        row: dict[str, Any] = {
            "task": task,
            "wall_s": round(_median(mine, "wall"), 3),
            "python_cpu_s": round(_median(mine, "own"), 3),
            "planner_cpu_s": round(_median(mine, "children"), 3),
            "statuses": sorted({r["status"] for r in mine}),
        }
        if other:
            row["wall_other_s"] = round(_median(other, "wall"), 3)
            row["python_cpu_other_s"] = round(_median(other, "own"), 3)
            row["same_first_plan"] = all(r["steps"] == other[0]["steps"] for r in (*mine, *other))
        out.append(row)
        print(row, file=sys.stderr)
    return out


def table(rows: list[dict[str, Any]], command: str, repeats: int, against: Path | None) -> str:
    lines = [
        f"# Time to the first skeleton, median of {repeats} fresh processes per row",
        "",
        f"Command: `{command}`",
        "",
    ]

    def met(r: dict[str, Any]) -> str:
        return "yes" if r["wall_s"] < TARGET_S else "no"

    if against is None:
        header = ["task", "wall (s)", "Python CPU (s)", "planner CPU (s)", "< 1 s"]
        cells = [[r["task"], r["wall_s"], r["python_cpu_s"], r["planner_cpu_s"], met(r)] for r in rows]
        lines.append(report.markdown_table(header, cells, "lrrrl"))
    else:
        header = ["task", "wall (s)", "wall, other (s)", "wall ratio", "Python CPU (s)", "other (s)"]
        header += ["CPU ratio", "same first plan", "< 1 s"]
        cells = [
            [
                r["task"],
                r["wall_s"],
                r["wall_other_s"],
                report.ratio(r["wall_s"], r["wall_other_s"]),
                r["python_cpu_s"],
                r["python_cpu_other_s"],
                report.ratio(r["python_cpu_s"], r["python_cpu_other_s"]),
                "yes" if r["same_first_plan"] else "no",
                met(r),
            ]
            for r in rows
        ]
        lines += [f"This tree against `{against}` (alternating ABBA).", ""]
        lines.append(report.markdown_table(header, cells, "lrrrrrrll"))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="etamp bench first_skeleton", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=ROWS, help=f"rows (default: {' '.join(ROWS)})")
    report.comparison_arguments(p, 5, "fresh processes per row and tree")
    args = p.parse_args(argv)
    report.check_comparison(p, args)
    rows = measure(args.tasks, args.repeats, args.against)
    command = "etamp bench first_skeleton " + " ".join(argv if argv is not None else sys.argv[1:])
    text = table(rows, command.strip(), args.repeats, args.against)
    report.write_table(args.out, "first_skeleton", text, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
