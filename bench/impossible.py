"""``etamp bench impossible``: how fast a task without a plan fails, and with what reason.

The row of issue 12: transport-1's scene with the goal region shrunk to 3 x 3 cm, smaller than the 5 x 5
cm body, planned as a custom scene in this process (workers 0) with a 90 s budget, ``--repeats`` times
(search seeds 0, 1, ...). Before the planner knew certain failures, such a job ran its whole budget
(1.2M iterations). Target: a failure in under 5 s naming the body and the region. Writes
``impossible.md`` and ``.json`` to ``--out`` (default bench/results/<date>/).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from bench import report

TARGET_S = 5.0


def too_small_region_scene() -> dict[str, Any]:
    from domains.registry import make_scene

    scene = make_scene("transport", 1, seed=0).model_dump(mode="json")
    scene["family"] = "custom"
    for region in scene["regions"]:
        if region["name"] == "region2":
            region["size"] = [0.03, 0.03]  # body1 is 5 x 5 cm
    return scene


def run(repeats: int, budget_s: float) -> list[dict[str, Any]]:
    from services.coordinator.evaluator_factory import evaluator_factory
    from services.coordinator.pipeline import run_pipeline
    from services.coordinator.spec import JobSpec

    task = {"family": "custom", "scene": too_small_region_scene()}
    rows = []
    with evaluator_factory(workers=0) as factory:
        for seed in range(repeats):
            started = time.perf_counter()
            outcome = run_pipeline(JobSpec(task=task, budget_s=budget_s, seed=seed), factory)
            wall = time.perf_counter() - started
            rows.append(
                {"seed": seed, "status": outcome.status, "wall_s": round(wall, 3), "reason": outcome.reason}
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="etamp bench impossible", description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="runs, search seeds 0.. (default 5)")
    p.add_argument("--budget", type=float, default=90.0, help="budget per run in seconds (default 90)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    if args.repeats < 1 or args.budget <= 0:
        p.error("--repeats must be at least 1 and --budget positive")
    rows = run(args.repeats, args.budget)
    times = [r["wall_s"] for r in rows]
    named = all(
        r["status"] == "failed" and "body1" in (r["reason"] or "") and "region2" in (r["reason"] or "")
        for r in rows
    )
    met = named and max(times) < TARGET_S
    command = "etamp bench impossible " + " ".join(argv if argv is not None else sys.argv[1:])
    reasons = sorted({r["reason"] or "" for r in rows})
    text = "\n".join(
        [
            "# A goal region smaller than the body (transport-1 scene, region2 3 x 3 cm, body1 5 x 5 cm)",
            "",
            f"Command: `{command.strip()}`",
            "",
            f"Runs: {len(rows)}, budget {args.budget:g} s; "
            f"statuses: {', '.join(sorted({r['status'] for r in rows}))}",
            f"Time to the failure: median {statistics.median(times):.2f} s, max {max(times):.2f} s "
            f"(target < {TARGET_S:g} s, naming the body and the region: {'met' if met else 'missed'})",
            "",
            "Reasons given:",
            *[f"- {why}" for why in reasons],
        ]
    )
    report.write_table(args.out, "impossible", text + "\n", rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
