"""``etamp bench plan``: the planning benchmark, in one process (workers 0) or on local worker processes
(``--workers N ...``): eTAMP and its variants.

Per row ``--seeds`` seeded instances (seed i: scene and search), ``--budget`` seconds each (default 120):
success rate, median and p90 wall time, the median time to the first skeleton (when the search could
start), the median number of stream evaluations and their mean cost (the evaluators' own time, per stream
kind in a second table), against the targets of issues 12 and 23 for this machine. Writes ``runs.csv``,
``machine.json`` and ``table.md`` to ``bench/results/<date>/plan/`` (or ``--out``). Planners
(``--planners``): ``eTAMP`` (the default), ``eTAMP-undirected`` (no failure-directed skeletons),
``eTAMP-fixed-k`` (the paper's fixed top-50) and ``single-skeleton`` (k=1).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import statistics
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
# (success at least, median below) per row: issue 23's targets; for the rows that must be no slower, the
# medians committed before it (bench/results/2026-12-15/plan); the rest are issue 12's
TARGETS: dict[str, tuple[float, float | None]] = {
    "transport-1": (1.0, 0.16),
    "transport-2": (1.0, 0.38),
    "transport-3": (1.0, 2.46),
    "transport-4": (1.0, 5.0),
    "transport-5": (0.9, None),
    "transport-6": (1.0, None),
    "cook-3": (1.0, 1.78),
    "cook-5": (1.0, 11.3),
    "cook-6": (1.0, 5.0),
    "cook-8": (1.0, 15.0),
    "regrasp-1": (1.0, 2.01),
}
NO_SLOWER = {"transport-1", "transport-2", "regrasp-1"}  # their bound is the earlier median: <= it
EVAL_TARGET_MS = {"cook-6": 15.0}  # issue 23: mean evaluation cost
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
        "--workers",
        nargs="+",
        type=int,
        default=[0],
        metavar="N",
        help="0: evaluate in this process (default); N: on N local worker processes; several: each",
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


def _eval_ms(runs: list[dict[str, Any]]) -> float | None:
    """Mean cost of one stream evaluation over ``runs`` (ms): their evaluators' time / evaluations."""
    timed = [r for r in runs if r.get("eval_s") is not None]  # rows written before issue 23 have none
    n = sum(int(r.get("evaluations") or 0) for r in timed)
    seconds = sum(float(r["eval_s"]) for r in timed)
    return 1000 * seconds / n if n else None


def _kinds(runs: list[dict[str, Any]]) -> dict[str, tuple[int, float]]:
    """Evaluations and seconds per stream kind over ``runs``."""
    out: dict[str, list[float]] = {}
    for r in runs:
        for kind, v in json.loads(r.get("stream_time") or "{}").items():
            entry = out.setdefault(kind, [0, 0.0])
            entry[0] += int(v.get("evaluations", 0))
            entry[1] += float(v.get("seconds", 0.0))
    return {k: (int(n), s) for k, (n, s) in sorted(out.items())}


def table(rows: list[dict[str, Any]], command: str) -> str:
    for r in rows:
        r.setdefault("workers", 0)
    summaries = report.summarize(rows, ("task", "planner", "workers"))
    header = ["task", "planner", "workers", "seeds", "success", "median (s)", "p90 (s)", "first skeleton (s)"]
    header += ["evaluations (median)", "eval ms (mean)", "skeleton planner", "target", "met", "first < 1 s"]
    lines: list[list[Any]] = []
    kinds: list[list[Any]] = []
    for s in summaries:
        runs = [
            r
            for r in rows
            if r["task"] == s["task"] and r["planner"] == s["planner"] and r["workers"] == s["workers"]
        ]
        firsts = sorted(float(r["skeleton_s"]) for r in runs if r.get("skeleton_s") is not None)
        first = firsts[len(firsts) // 2] if firsts else None
        evals = [int(r["evaluations"]) for r in runs if r.get("evaluations") is not None]
        eval_ms = _eval_ms(runs)
        used = sorted({str(r["skeleton_planner"]) for r in runs if r.get("skeleton_planner")})
        target = TARGETS.get(s["task"]) if s["planner"] == "eTAMP" else None
        met, want = "", ""
        if target is not None:
            rate, median = target
            bound = "<=" if s["task"] in NO_SLOWER else "<"
            want = f">= {rate:.0%}" + (f", {bound} {median:g} s" if median is not None else "")
            got = s["median_s"] if s["median_s"] is not None else 1e9
            ok = s["success_rate"] >= rate and (
                median is None or got < median or (bound == "<=" and got == median)
            )
            if s["task"] in EVAL_TARGET_MS:
                want += f", eval < {EVAL_TARGET_MS[s['task']]:g} ms"
                ok = ok and eval_ms is not None and eval_ms < EVAL_TARGET_MS[s["task"]]
            met = "yes" if ok else "no"
        fast_first = "" if first is None else ("yes" if first < FIRST_SKELETON_TARGET_S else "no")
        paper = PAPER_S.get(s["task"]) if s["planner"] == "eTAMP" else None
        lines.append(
            [
                *(s["task"], s["planner"], s["workers"], s["runs"], f"{s['success_rate']:.0%}"),
                *(report._fmt(s["median_s"]), report._fmt(s["p90_s"]), report._fmt(first)),
                *(statistics.median(evals) if evals else "", report._fmt(eval_ms), ", ".join(used)),
                *(want, met, fast_first, "" if paper is None else f"{paper:g}"),
            ]
        )
        per_kind = ", ".join(f"{k} {1000 * sec / n:.1f} ms x{n}" for k, (n, sec) in _kinds(runs).items() if n)
        if per_kind:
            kinds.append([s["task"], s["workers"], per_kind])
    notes = report.failure_notes(summaries)
    return (
        f"# Planning benchmark\n\nCommand: `{command}`\n\n"
        "Workers 0: one process, evaluations in it; N: N local worker processes. Times are time to a plan\n"
        "over the successful runs, skeleton stage included (a success: a plan the independent validator\n"
        f"accepts; {report.invalid_note(rows)}); 'first skeleton' is when the search could start; 'eval\n"
        "ms' is the evaluators' own time per stream evaluation, over all runs of the row. 'met' needs the\n"
        "success rate and the median under the target (and the evaluation cost where one is set). Budget\n"
        "per run: "
        f"{max(float(r['budget_s']) for r in rows):g} s.\n\n"
        + report.markdown_table([*header, "paper (s)"], lines, "llrrrrrrrrllllr")
        + "\n"
        + (
            "\nTime per stream kind (mean per evaluation x evaluations, all runs of the row):\n\n"
            + report.markdown_table(["task", "workers", "stream kinds"], kinds, "lrl")
            + "\n"
            if kinds
            else ""
        )
        + (f"\nFailures by kind:\n\n{notes}\n" if notes else "")
    )


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    command = "etamp bench plan " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.from_csv is not None:
        if not args.from_csv.is_file():
            print(f"error: no such runs.csv: {args.from_csv}", file=sys.stderr)
            return 2
        report.write_table(args.out or args.from_csv.parent, "table", table(read_csv(args.from_csv), command))
        return 0
    try:
        tasks = [parse_task(t) for t in args.tasks]
    except ValueError as exc:
        print(f"error: --tasks: {exc}", file=sys.stderr)
        return 2
    if args.seeds < 1 or args.budget <= 0 or any(w < 0 for w in args.workers):
        print("error: --seeds must be >= 1, --budget > 0 and --workers >= 0", file=sys.stderr)
        return 2
    rank = {p: n for n, p in enumerate(args.planners)}
    runs = [
        Run(t, s, p, w, args.budget)
        for w in args.workers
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
    report.write_table(out, "table", table(rows, command))  # the data: runs.csv, written as it ran
    return 0


if __name__ == "__main__":
    sys.exit(main())
