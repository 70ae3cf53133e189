"""``etamp bench plan``: the planning benchmark of issue 4, in one process (workers 0), k=50 and k=1.

Per row ``--seeds`` seeded instances (seed i: scene and search), ``--budget`` seconds each (default 120):
success rate, median and p90 wall time, against the targets for this machine. Writes ``runs.csv``,
``machine.json`` and ``table.md`` to ``bench/results/<date>/plan/`` (or ``--out``).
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
ROWS = ["transport-1", "transport-2", "transport-3", "cook-2", "cook-3", "cook-5", "regrasp"]
TARGETS_S = {"transport-1": 0.5, "transport-2": 2.0, "transport-3": 8.0, "regrasp-1": 20.0, "cook-3": 20.0,
             "cook-5": 90.0}
PAPER_S = {"transport-1": 3.94, "transport-2": 11.95, "transport-3": 157.7, "regrasp-1": 235.63}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="etamp bench plan", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20, help="seeded instances per row (default 20)")
    p.add_argument("--budget", type=float, default=120.0, help="budget per run in seconds (default 120)")
    p.add_argument("--tasks", nargs="+", default=ROWS, metavar="TASK", help=f"rows (default: {' '.join(ROWS)})")
    p.add_argument("--planners", nargs="+", choices=tuple(PLANNERS), default=list(PLANNERS),
                   help="eTAMP (k=50) and/or single-skeleton (k=1); default both")
    p.add_argument("--regrasp-once", action="store_true", help="regrasp with k=50 only (while it cannot plan)")
    p.add_argument("--out", type=Path, default=None, help="results directory (default bench/results/<date>/plan)")
    p.add_argument("--from-csv", type=Path, default=None, help="rebuild the table from this runs.csv; plan nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def table(rows: list[dict[str, Any]], command: str) -> str:
    summaries = report.summarize(rows, ("task", "planner"))
    head = ("| task | planner | k | seeds | success | median (s) | p90 (s) | target (s) | met | paper (s) |\n"
            "|---|---|---:|---:|---:|---:|---:|---:|---|---:|")
    lines = []
    for s in summaries:
        target = TARGETS_S.get(s["task"]) if s["planner"] == "eTAMP" else None
        met = "" if target is None else ("yes" if s["success_rate"] == 1 and s["median_s"] <= target else "no")
        paper = PAPER_S.get(s["task"]) if s["planner"] == "eTAMP" else None
        lines.append(f"| {s['task']} | {s['planner']} | {PLANNERS[s['planner']]} | {s['runs']} | "
                     f"{s['success_rate']:.0%} | {report._fmt(s['median_s'])} | {report._fmt(s['p90_s'])} | "
                     f"{'' if target is None else f'{target:g}'} | {met} | {'' if paper is None else f'{paper:g}'} |")
    notes = report.failure_notes(summaries)
    return (f"# Planning benchmark (issue 4): one process, workers 0\n\nCommand: `{command}`\n\n"
            "Times are time to a plan over the successful runs (a success: a plan the independent validator\n"
            f"accepts; {report.invalid_note(rows)}); 'met' needs 100% success and the median\n"
            "under the target. Budget per run: "
            f"{max(float(r['budget_s']) for r in rows):g} s.\n\n" + head + "\n" + "\n".join(lines) + "\n"
            + (f"\nFailures by kind:\n\n{notes}\n" if notes else ""))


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
    runs = [Run(t, s, p, 0, args.budget) for p in args.planners for t in tasks for s in range(args.seeds)
            if not (args.regrasp_once and t.family == "regrasp" and p != "eTAMP")]
    runs.sort(key=lambda r: (r.task.family == "regrasp", rank[r.planner], r.task.bodies, r.task.family, r.instance))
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
