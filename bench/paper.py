"""``etamp bench --suite paper``: the paper's benchmark,
eTAMP (k=50) against the single-skeleton baseline (k=1).

Tasks transport 1/2/3, cook 1..5, regrasp; ``--instances`` seeded instances each (instance i: scene seed i
and search seed i); workers 1 and 2 (local worker processes over Zenoh); ``--budget`` seconds per run.
Writes ``runs.csv`` (one row per run, appended as runs finish), ``machine.json``, ``table.md`` (with the
paper's figures beside ours) and ``fig6.png`` to ``bench/results/<date>/`` or ``--out``.
``--from-csv FILE`` rebuilds the table and plot from a runs.csv without planning anything.
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from pathlib import Path
from typing import Any

from bench import report
from bench.runs import PLANNERS, Run, Task, parse_task, read_csv, run_series, write_csv

RESULTS = Path(__file__).resolve().parent / "results"
SUITE = [
    "transport-1",
    "transport-2",
    "transport-3",
    "cook-1",
    "cook-2",
    "cook-3",
    "cook-4",
    "cook-5",
    "regrasp",
]
QUICK = {"tasks": ["transport-1", "transport-2", "cook-1"], "instances": 2, "workers": [1], "budget": 20.0}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="etamp bench paper", description=__doc__.splitlines()[0])
    p.add_argument("--suite", choices=("paper",), default="paper", help="the suite (only 'paper')")
    p.add_argument(
        "--tasks",
        nargs="+",
        default=None,
        metavar="TASK",
        help=f"tasks to run, e.g. transport-2 cook-5 regrasp (default: {' '.join(SUITE)})",
    )
    p.add_argument("--instances", type=int, default=None, help="seeded instances per task (default 20)")
    p.add_argument(
        "--workers", type=int, nargs="+", default=None, help="worker-process counts (default: 1 2)"
    )
    p.add_argument(
        "--planners",
        nargs="+",
        choices=tuple(PLANNERS),
        default=["eTAMP", "single-skeleton"],
        help="planners (default: eTAMP and the single-skeleton baseline)",
    )
    p.add_argument("--budget", type=float, default=None, help="budget per run in seconds (default 300)")
    p.add_argument(
        "--regrasp-once",
        action="store_true",
        help="run regrasp once per instance only (eTAMP, the first workers count): while it cannot plan",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a small subset (transport-1/2, cook-1, 2 instances, workers 1, 20 s budget): a few minutes",
    )
    p.add_argument("--out", type=Path, default=None, help="results directory (default bench/results/<date>)")
    p.add_argument(
        "--from-csv",
        type=Path,
        nargs="+",
        default=None,
        metavar="CSV",
        help="rebuild table and plot from these runs.csv files (merged); plan nothing",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def plan_runs(
    tasks: list[Task],
    instances: int,
    workers: list[int],
    planners: list[str],
    budget: float,
    regrasp_once: bool = False,
) -> list[Run]:
    """The runs of a suite, cheapest first: eTAMP before the baseline (which burns its budget when it
    dead-ends), fewer bodies first, regrasp last; all of one workers count together."""
    runs = []
    for w in workers:
        for planner in planners:
            for task in tasks:
                if regrasp_once and task.family == "regrasp" and (w != workers[0] or planner != planners[0]):
                    continue
                runs.extend(Run(task, i, planner, w, budget) for i in range(instances))
    rank = {p: n for n, p in enumerate(planners)}
    return sorted(
        runs,
        key=lambda r: (
            workers.index(r.workers),
            r.task.family == "regrasp",
            rank[r.planner],
            r.task.bodies,
            r.task.family,
            r.instance,
        ),
    )


def write_report(rows: list[dict[str, Any]], out: Path, command: str) -> str:
    """table.md and fig6.png in ``out`` from ``rows``; returns the markdown."""
    summaries = report.summarize(rows, ("task", "planner", "workers"))
    plot = report.plot_fig6(summaries, out / "fig6.png")
    notes = report.failure_notes(summaries)
    text = (
        f"# Paper suite: eTAMP (k=50) vs single-skeleton baseline (k=1)\n\n"
        f"Command: `{command}`\n\n"
        "Times are the job's time to a plan (skeleton stage + search) "
        "over the *successful* runs; success is\n"
        "the share of runs that returned a plan within the budget "
        "*and* whose plan the independent validator\n"
        f"accepted ({report.invalid_note(rows)}). Paper figures: eTAMP from Table II/III\n"
        "(cook: the paper gives only Fig. 6), Adaptive PDDLStream from the same tables (700 s timeout).\n"
        "The machine is described in machine.json.\n\n"
        + report.paper_table(summaries)
        + f"\n![time against number of bodies]({plot.name})\n\n"
        "Plot: median time per task with failed runs counted at the budget (the paper's 700 s convention\n"
        "for its timeouts); the dotted line is the budget; a label gives the success rate where below 100%.\n"
        + (f"\nFailures by kind:\n\n{notes}\n" if notes else "")
    )
    report.write_table(out, "table", text)  # the data: runs.csv, written as it ran
    return text


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    command = "etamp bench " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.from_csv is not None:
        missing = [str(f) for f in args.from_csv if not f.is_file()]
        if missing:
            print(f"error: no such runs.csv: {', '.join(missing)}", file=sys.stderr)
            return 2
        out = args.out or args.from_csv[0].parent
        out.mkdir(parents=True, exist_ok=True)
        rows = [row for f in args.from_csv for row in read_csv(f)]
        if len(args.from_csv) > 1:  # keep the merged rows beside the table they make
            write_csv(rows, out / "runs.csv")
        write_report(rows, out, command)
        return 0
    quick = QUICK if args.quick else {}
    try:
        tasks = [parse_task(t) for t in (args.tasks or quick.get("tasks") or SUITE)]
    except ValueError as exc:
        print(f"error: --tasks: {exc}", file=sys.stderr)
        return 2
    instances = args.instances or quick.get("instances") or 20
    workers = args.workers or quick.get("workers") or [1, 2]
    budget = args.budget or quick.get("budget") or 300.0
    if instances < 1 or budget <= 0 or any(w < 0 for w in workers):
        print("error: --instances must be >= 1, --budget > 0 and --workers >= 0", file=sys.stderr)
        return 2
    runs = plan_runs(tasks, instances, workers, args.planners, budget, args.regrasp_once)
    out = args.out or RESULTS / dt.date.today().isoformat()
    out.mkdir(parents=True, exist_ok=True)
    report.write_machine(out / "machine.json")
    print(f"{len(runs)} runs, at most {len(runs) * budget / 60:.0f} min; results in {out}", flush=True)
    rows = run_series(runs, csv_path=out / "runs.csv", progress=not args.no_progress, title="paper suite")
    write_report(rows, out, command)
    return 0


if __name__ == "__main__":
    sys.exit(main())
