"""``etamp bench examples``: the example domain packages planned end to end, every plan replayed.

Each row is one problem of ``examples/`` (blocks1d: one block makes room for another, pure Python;
kitchen: a Kuka iiwa washes and cooks two blocks in pybullet; fill1d: two blocks into a region a third
fills, pure Python in PDDLStream's shape), planned ``--seeds`` times in this process
(workers 0, the planner's ``auto`` choice, ``stop=first``) as ``etamp plan --package`` does. A success is a
plan that the package's replay (its semantics and its ``validate`` hook, as ``etamp validate`` runs them)
accepts. Writes ``examples.md`` and ``.json`` to ``--out`` (default bench/results/<date>/).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from bench import report

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
PROBLEMS = {  # row -> (package, problem file without its suffix)
    "blocks1d/blocked": ("examples.blocks1d", EXAMPLES / "blocks1d" / "problems" / "blocked"),
    "kitchen/cook2": ("examples.kitchen", EXAMPLES / "kitchen" / "problems" / "cook2"),
    "fill1d/fill": ("examples.fill1d", EXAMPLES / "fill1d" / "problems" / "fill"),
}


def plan_once(
    package: str, problem: Path, seed: int, budget_s: float, factory: Any, root_widening: str = "work"
) -> dict[str, Any]:
    """One planned run: its status, wall time, plan length and cost, and the replay's verdict."""
    from domains.package_replay import replay
    from services.coordinator.pipeline import run_pipeline
    from services.coordinator.spec import JobSpec

    task = {
        "family": "package",
        "package": package,
        "problem": problem.with_suffix(".pddl").read_text(),
        "values": json.loads(problem.with_suffix(".json").read_text()),
    }
    spec = JobSpec(task=task, budget_s=budget_s, stop="first", seed=seed)
    started = time.perf_counter()
    outcome = run_pipeline(spec, factory, root_widening=root_widening)
    wall = time.perf_counter() - started
    issues = replay(outcome.plan) if outcome.status == "succeeded" and outcome.plan else None
    return {
        "seed": seed,
        "status": outcome.status,
        "wall_s": round(wall, 3),
        "actions": len(outcome.plan["actions"]) if outcome.plan else None,
        "cost": (outcome.plan or {}).get("cost"),
        "valid": issues is not None and not issues,
        "issue": issues[0] if issues else outcome.reason,
    }


def summary(row: str, runs: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in runs if r["valid"]]
    times = sorted(r["wall_s"] for r in ok)
    return {
        "problem": row,
        "seeds": len(runs),
        "valid": len(ok),
        "median_s": round(statistics.median(times), 3) if times else None,
        "max_s": times[-1] if times else None,
        "actions": sorted({r["actions"] for r in ok}),
        "costs": sorted({r["cost"] for r in ok if r["cost"] is not None}),
        "failures": sorted({r["issue"] for r in runs if not r["valid"] and r["issue"]}),
    }


def table(rows: list[dict[str, Any]], command: str) -> str:
    lines = [
        "# The example domain packages, planned end to end (one process, workers 0)",
        "",
        f"Command: `{command}`",
        "",
        report.markdown_table(
            ["problem", "seeds", "valid plans", "median (s)", "max (s)", "actions", "costs"],
            (
                [
                    *(s[k] for k in ("problem", "seeds", "valid", "median_s", "max_s")),
                    ", ".join(map(str, s["actions"])),
                    ", ".join(f"{c:.2f}" for c in s["costs"]),
                ]
                for s in rows
            ),
            "lrrrrll",
        ),
    ]
    failures = [f"- {s['problem']}: {why}" for s in rows for why in s["failures"]]
    lines += ["", "A valid plan: one that the package's replay and validate hook accept (`etamp validate`)."]
    lines += ["Time: the whole job in process (skeleton stage, search, plan file), after one warm-up run."]
    if failures:
        lines += ["", "Failures:", *failures]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="etamp bench examples", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=5, help="seeds per problem (default 5)")
    p.add_argument("--budget", type=float, default=60.0, help="budget per run in seconds (default 60)")
    p.add_argument("--problems", nargs="+", choices=sorted(PROBLEMS), default=sorted(PROBLEMS))
    p.add_argument(
        "--root-widening",
        choices=["work", "visits", "both"],
        default="work",
        help="what the root's widening counts (default work; both: each seed with visits, then work)",
    )
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    if args.seeds < 1 or args.budget <= 0:
        p.error("--seeds must be at least 1 and --budget positive")
    from services.coordinator.evaluator_factory import evaluator_factory

    rows, runs = [], {}
    variants = ["visits", "work"] if args.root_widening == "both" else [args.root_widening]
    with evaluator_factory(workers=0) as factory:
        for row in args.problems:
            package, problem = PROBLEMS[row]
            plan_once(
                package, problem, 0, args.budget, factory
            )  # warm-up: imports, worlds, first planner call
            by_variant: dict[str, list[dict[str, Any]]] = {v: [] for v in variants}
            for s in range(1, args.seeds + 1):  # the variants alternate per seed
                for v in variants:
                    by_variant[v].append(plan_once(package, problem, s, args.budget, factory, v))
            for v in variants:
                name = row if len(variants) == 1 else f"{row} (root: {v})"
                runs[name] = by_variant[v]
                rows.append(summary(name, runs[name]))
    command = "etamp bench examples " + " ".join(argv if argv is not None else sys.argv[1:])
    text = table(rows, command.strip())
    report.write_table(args.out, "examples", text, {"summary": rows, "runs": runs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
