"""``etamp bench port``: PDDLStream's continuous_tamp problems through the port (examples/pddlstream_tamp).

Each run is one whole ``etamp plan --package examples.pddlstream_tamp --problem-name P --search-seed S``
process (in process, ``--workers 0``), timed from outside; a success is a plan that ``etamp validate``
replays as valid. Per problem: successes, the median whole-process wall time of the successes, and the
median time the job itself reports (``time_s``: from the task's preparation to its plan), so that start-up
is the difference. Needs a PDDLStream checkout (examples/pddlstream_checkout.py): without one it says so
and measures nothing. Writes ``port.md`` and ``port.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench import report

HERE = Path(__file__).resolve().parents[1]
PORT = "examples.pddlstream_tamp"
PROBLEMS = ["mirror", "blocked", "blocked_cost", "tight", "dual", "cook"]


def _etamp(*args: str, timeout: float) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return subprocess.run(
        [sys.executable, "-m", "services.cli", *args],
        cwd=HERE,
        env={**env, "PYTHONPATH": str(HERE)},
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def one_run(problem: str, seed: int, budget: float, folder: Path) -> dict[str, Any]:
    out = folder / f"{problem}-{seed}.json"
    t0 = time.perf_counter()
    proc = _etamp(
        "plan",
        "--package",
        PORT,
        "--problem-name",
        problem,
        "--search-seed",
        str(seed),
        "--budget",
        str(budget),
        "--out",
        str(out),
        "--json",
        timeout=budget + 120,
    )
    wall = time.perf_counter() - t0
    outcome = json.loads(proc.stdout) if proc.stdout.strip().startswith("{") else {}
    valid = False
    if proc.returncode == 0:
        valid = _etamp("validate", str(out), timeout=120).returncode == 0
    plan = outcome.get("plan") or {}
    return {
        "problem": problem,
        "seed": seed,
        "status": outcome.get("status", f"exit {proc.returncode}"),
        "valid": valid,
        "wall_s": round(wall, 3),
        "job_s": plan.get("time_s"),
        "actions": len(plan.get("actions") or []),
        "reason": (outcome.get("reason") or proc.stderr.strip()[-300:])[:300] if not valid else None,
    }


def table(rows: list[dict[str, Any]], command: str, seeds: int, budget: float) -> str:
    lines = [
        f"# PDDLStream's continuous_tamp through the port, `etamp plan` whole process ({seeds} seeds)",
        "",
        f"Command: `{command}`",
        "",
        f"Budget {budget:g} s per run, in process (`--workers 0`), `--search-seed 0..{seeds - 1}`; a success "
        "is a plan that `etamp validate` replays as valid. Load average at the end: "
        + ", ".join(f"{x:.2f}" for x in os.getloadavg())
        + ".",
        "",
    ]
    cells = []
    for problem in dict.fromkeys(r["problem"] for r in rows):
        runs = [r for r in rows if r["problem"] == problem]
        ok = [r for r in runs if r["valid"]]
        wall = statistics.median(r["wall_s"] for r in ok) if ok else None
        job = statistics.median(r["job_s"] for r in ok) if ok else None
        why = sorted({(r["reason"] or "")[:90] for r in runs if not r["valid"]})
        startup = wall - job if wall is not None and job is not None else None
        cells.append([problem, f"{len(ok)}/{len(runs)}", _f(wall), _f(job), _f(startup), "; ".join(why)])
    header = ["problem", "valid plans", "median wall (s)", "median job time (s)", "start-up and exit (s)"]
    lines.append(report.markdown_table([*header, "failures"], cells, "lrrrrl"))
    return "\n".join(lines) + "\n"


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="etamp bench port", description=__doc__.splitlines()[0])
    p.add_argument("--problems", nargs="+", default=PROBLEMS, help=f"default: {' '.join(PROBLEMS)}")
    p.add_argument("--seeds", type=int, default=5, help="search seeds per problem (default 5)")
    p.add_argument("--budget", type=float, default=60.0, help="seconds per run (default 60)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    from examples.pddlstream_checkout import missing

    why = missing()
    if why is not None:
        print(f"etamp bench port: skipped: {why}", file=sys.stderr)
        return 0
    rows = []
    with tempfile.TemporaryDirectory(prefix="etamp-port-") as tmp:
        for problem in args.problems:
            for seed in range(args.seeds):
                rows.append(one_run(problem, seed, args.budget, Path(tmp)))
                print(rows[-1], file=sys.stderr)
    command = "etamp bench port " + " ".join(argv if argv is not None else sys.argv[1:])
    report.write_table(args.out, "port", table(rows, command.strip(), args.seeds, args.budget), rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
