"""``etamp bench planner_choice``: the measurements behind ``--planner auto`` (issue 12).

For each task: the length of its first greedy plan (the feature ``auto`` decides on), the size of the
grounded task, and the wall time of a top-50 call with K* and with SymK at the first planning level,
each on the grounding it gets in the skeleton producer. Rows: transport 1-6, cook 1-8, regrasp. Writes
``planner_choice.md`` and ``.json`` to ``--out`` (default bench/results/<date>/).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from bench import report

ROWS = [("transport", n) for n in range(1, 7)] + [("cook", n) for n in range(1, 9)] + [("regrasp", 1)]


def measure(family: str, bodies: int, k: int, timeout_s: float) -> dict[str, Any]:
    from domains.symbolic import symbolic_task
    from services.planner.skeletons.producer import SkeletonProducer, choose_planner
    from services.planner.skeletons.topk import first_plan, run_sas

    producer = SkeletonProducer(symbolic_task(family, bodies), k=k, nice=0, budget_s=timeout_s * 4)
    assert producer._to_planning_level() is None
    row: dict[str, Any] = {
        "task": f"{family}-{bodies}",
        "level": producer._exp.level,
        "objects": len(producer._exp.objects),
        "facts": len(producer._exp.facts.order),
    }
    for planner in ("kstar", "symk"):
        producer.planner = planner  # the grounding this planner gets (SymK: the translator on big tasks)
        t = time.perf_counter()
        sas = producer._sas()
        row[f"{planner}_ground_s"] = round(time.perf_counter() - t, 3)
        if planner == "kstar":
            t = time.perf_counter()
            out = first_plan(sas.sas, timeout_s)
            row["first_plan_s"] = round(time.perf_counter() - t, 3)
            row["first_plan_steps"] = len(out.plans[0].actions) if out.plans else None
            row["operators"] = sas.operators
        out = run_sas(planner, sas.sas, k, timeout_s)
        row[f"{planner}_s"] = round(out.elapsed_s, 3) if out.status == "ok" else None
        row[f"{planner}_plans"] = len(out.plans)
        row[f"{planner}_status"] = out.status
    row["auto"] = choose_planner(row["first_plan_steps"]) if row["first_plan_steps"] else None
    return row


def table(rows: list[dict[str, Any]], k: int, timeout_s: float, command: str) -> str:
    head = (
        f"# Which top-k planner (`--planner auto`): top-{k} at the first planning level, "
        f"{timeout_s:g} s limit\n\n"
        f"Command: `{command}`\n\n"
    )

    def t(r: dict[str, Any], planner: str) -> str:
        if r[f"{planner}_s"] is None:
            return f"{r[f'{planner}_status']} ({r[f'{planner}_plans']} plans)"
        return f"{r[f'{planner}_s']:.2f}"

    header = ["task", "first plan (actions)", "first plan (s)", "objects", "operators", "K* (s)", "SymK (s)"]
    cells = [
        [
            r["task"],
            r["first_plan_steps"],
            f"{r['first_plan_s']:.2f}",
            r["objects"],
            r["operators"],
            t(r, "kstar"),
            t(r, "symk"),
            r["auto"],
        ]
        for r in rows
    ]
    return head + report.markdown_table([*header, "auto"], cells, "lrrrrrrl") + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="etamp bench planner_choice", description=__doc__.splitlines()[0])
    p.add_argument("--k", type=int, default=50)
    p.add_argument("--timeout", type=float, default=60.0, help="per planner call (default 60 s)")
    p.add_argument("--tasks", nargs="+", default=None, metavar="TASK", help="e.g. transport-4 cook-6 regrasp")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    rows_wanted = ROWS
    if args.tasks:
        from bench.runs import parse_task

        rows_wanted = [(t.family, t.bodies) for t in map(parse_task, args.tasks)]
    command = "etamp bench planner_choice " + " ".join(argv if argv is not None else sys.argv[1:])
    rows = []
    for family, bodies in rows_wanted:
        rows.append(measure(family, bodies, args.k, args.timeout))
        print(json.dumps(rows[-1]), flush=True)
    report.write_table(args.out, "planner_choice", table(rows, args.k, args.timeout, command), rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
