"""``etamp bench plan``: the planning benchmark, in one process (workers 0): eTAMP and its variants.

Per row ``--seeds`` seeded instances (seed i: scene and search), ``--budget`` seconds each (default 120):
success rate, median and p90 wall time and the median time to the first skeleton (when the search could
start), against the targets of issues 4 and 12 for this machine. Writes ``runs.csv``, ``machine.json`` and
``table.md`` to ``bench/results/<date>/plan/`` (or ``--out``). Planners (``--planners``): ``eTAMP`` (the
default), ``eTAMP-undirected`` (no failure-directed skeletons), ``eTAMP-fixed-k`` (the paper's fixed top-50)
and ``single-skeleton`` (k=1).
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from pathlib import Path
from typing import Any

from bench import report
from bench.runs import PLANNERS, Run, parse_task, read_csv, run_series

RESULTS = Path(__file__).resolve().parent / "results"
ROWS = [
    "transport-1",
    "transport-2",
    "transport-3",
    "transport-4",
    "transport-5",
    "transport-6",
    "cook-1",
    "cook-2",
    "cook-3",
    "cook-4",
    "cook-5",
    "cook-6",
    "cook-7",
    "cook-8",
    "regrasp",
]
# (success at least, median below) per row: issue 12's targets, and the medians committed before it for the
# rows that must be no slower (bench/results/2026-12-12/plan, `etamp bench plan --seeds 5 --budget 20`)
TARGETS: dict[str, tuple[float, float | None]] = {
    "transport-1": (1.0, 0.3),
    "transport-2": (1.0, 0.5),
    "transport-3": (1.0, 2.46),
    "transport-4": (1.0, 5.0),
    "transport-5": (0.9, None),
    "transport-6": (0.8, None),
    "cook-3": (1.0, 1.78),
    "cook-5": (1.0, 11.3),
    "cook-6": (1.0, 10.0),
    "cook-8": (0.9, None),
    "regrasp-1": (1.0, 3.58),
}
FIRST_SKELETON_TARGET_S = 1.0
PAPER_S = {"transport-1": 3.94, "transport-2": 11.95, "transport-3": 157.7, "regrasp-1": 235.63}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="etamp bench plan", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10, help="seeded instances per row (default 10)")
    p.add_argument("--budget", type=float, default=120.0, help="budget per run in seconds (default 120)")
    p.add_argument(
        "--tasks", nargs="+", default=ROWS, metavar="TASK", help=f"rows (default: {' '.join(ROWS)})"
    )
    p.add_argument(
        "--planners",
        nargs="+",
        choices=tuple(PLANNERS),
        default=["eTAMP"],
        help="eTAMP (default) and/or its variants: eTAMP-undirected, eTAMP-fixed-k, single-skeleton",
    )
    p.add_argument(
        "--regrasp-once", action="store_true", help="regrasp with k=50 only (while it cannot plan)"
    )
    p.add_argument(
        "--out", type=Path, default=None, help="results directory (default bench/results/<date>/plan)"
    )
    p.add_argument(
        "--from-csv", type=Path, default=None, help="rebuild the table from this runs.csv; plan nothing"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def table(rows: list[dict[str, Any]], command: str) -> str:
    summaries = report.summarize(rows, ("task", "planner"))
    head = (
        "| task | planner | seeds | success | median (s) | p90 (s) | first skeleton (s) | skeleton planner | "
        "target | met | paper (s) |\n|---|---|---:|---:|---:|---:|---:|---|---|---|---:|"
    )
    lines = []
    for s in summaries:
        runs = [r for r in rows if r["task"] == s["task"] and r["planner"] == s["planner"]]
        firsts = sorted(float(r["skeleton_s"]) for r in runs if r.get("skeleton_s") is not None)
        first = firsts[len(firsts) // 2] if firsts else None
        used = sorted({str(r["skeleton_planner"]) for r in runs if r.get("skeleton_planner")})
        target = TARGETS.get(s["task"]) if s["planner"] == "eTAMP" else None
        met, want = "", ""
        if target is not None:
            rate, median = target
            want = f">= {rate:.0%}" + (f", < {median:g} s" if median is not None else "")
            ok = s["success_rate"] >= rate and (median is None or (s["median_s"] or 1e9) < median)
            ok = ok and first is not None and first < FIRST_SKELETON_TARGET_S
            met = "yes" if ok else "no"
        paper = PAPER_S.get(s["task"]) if s["planner"] == "eTAMP" else None
        lines.append(
            f"| {s['task']} | {s['planner']} | {s['runs']} | {s['success_rate']:.0%} | "
            f"{report._fmt(s['median_s'])} | {report._fmt(s['p90_s'])} | {report._fmt(first)} | "
            f"{', '.join(used)} | {want} | {met} | {'' if paper is None else f'{paper:g}'} |"
        )
    notes = report.failure_notes(summaries)
    return (
        f"# Planning benchmark: one process, workers 0\n\nCommand: `{command}`\n\n"
        "Times are time to a plan over the successful runs, skeleton stage included (a success: a plan the\n"
        f"independent validator accepts; {report.invalid_note(rows)}); 'first skeleton' is when the search\n"
        "could start. 'met' needs the success rate, the median under the target and the first skeleton\n"
        f"under {FIRST_SKELETON_TARGET_S:g} s. Budget per run: "
        f"{max(float(r['budget_s']) for r in rows):g} s.\n\n"
        + head
        + "\n"
        + "\n".join(lines)
        + "\n"
        + (f"\nFailures by kind:\n\n{notes}\n" if notes else "")
    )


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    command = "etamp bench plan " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.from_csv is not None:
        if not args.from_csv.is_file():
            print(f"error: no such runs.csv: {args.from_csv}", file=sys.stderr)
            return 2
        text = table(read_csv(args.from_csv), command)
        (args.out or args.from_csv.parent).mkdir(parents=True, exist_ok=True)
        ((args.out or args.from_csv.parent) / "table.md").write_text(text)
        print(text)
        return 0
    try:
        tasks = [parse_task(t) for t in args.tasks]
    except ValueError as exc:
        print(f"error: --tasks: {exc}", file=sys.stderr)
        return 2
    if args.seeds < 1 or args.budget <= 0:
        print("error: --seeds must be >= 1 and --budget > 0", file=sys.stderr)
        return 2
    rank = {p: n for n, p in enumerate(args.planners)}
    runs = [
        Run(t, s, p, 0, args.budget)
        for p in args.planners
        for t in tasks
        for s in range(args.seeds)
        if not (args.regrasp_once and t.family == "regrasp" and p != "eTAMP")
    ]
    runs.sort(
        key=lambda r: (r.task.family == "regrasp", rank[r.planner], r.task.bodies, r.task.family, r.instance)
    )
    out = args.out or RESULTS / dt.date.today().isoformat() / "plan"
    out.mkdir(parents=True, exist_ok=True)
    report.write_machine(out / "machine.json")
    print(f"{len(runs)} runs, at most {len(runs) * args.budget / 60:.0f} min; results in {out}", flush=True)
    rows = run_series(runs, csv_path=out / "runs.csv", progress=not args.no_progress, title="bench plan")
    text = table(rows, command)
    (out / "table.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
