"""``etamp bench pddlstream``: eTAMP and PDDLStream itself, side by side on PDDLStream's own examples.

A benchmark, never a test dependency: it uses an existing PDDLStream installation and skips, saying what it
looked for, when there is none. Nothing of PDDLStream is in this tree; ``bash bench/pddlstream_setup.sh``
sets one up in the cache below (a clone of caelan/pddlstream with Fast Downward built in
``downward/builds/release``, and a Python with numpy, scipy and pybullet for it). Where it looks:

- ``$ETAMP_PDDLSTREAM_HOME`` (default ``~/.cache/etamp/pddlstream/pddlstream``): the checkout, which the
  ports (``examples/pddlstream_*``) also read their domain and stream files from;
- ``$ETAMP_PDDLSTREAM_PYTHON`` (default ``venv/bin/python`` beside the checkout): the interpreter that runs
  PDDLStream.

Rows: continuous_tamp's problems (primitives.py's ``PROBLEMS``, two blocks as its run.py), discrete_tamp
(its run.py's one problem) and the pybullet kuka example, each where its port exists. Per round, for every
row, eTAMP first and then PDDLStream, with the round's seed (PDDLStream's ``random`` and numpy are seeded
with it before its ``main()``, as the port seeds a problem function, so a sampled problem such as cook is
the same instance for both). Each run is one whole process timed from outside: ``etamp plan --package PORT
--problem-name P --seed S --search-seed S`` (a success: a plan ``etamp validate`` replays as valid), and
PDDLStream's example ``run.main()`` with ``-a adaptive`` headless (its viewer and waits replaced by no-ops;
a success: its ``Solved: True``). The table gives successes, median whole-process wall time of the
successes, their ratio, and the machine's load. Writes ``pddlstream.md`` and ``pddlstream.json``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench import report

HERE = Path(__file__).resolve().parents[1]
HOME_ENV, PYTHON_ENV = "ETAMP_PDDLSTREAM_HOME", "ETAMP_PDDLSTREAM_PYTHON"
DEFAULT_HOME = "~/.cache/etamp/pddlstream/pddlstream"
TARGET_RATIO = 0.5  # the issue's target: eTAMP's median at most half of PDDLStream's


@dataclass(frozen=True)
class Row:
    name: str
    example: str  # PDDLStream's example (run_headless below)
    flags: tuple[str, ...]  # its run.py's flags
    port: str  # the package of the port
    problem: str  # the port's PROBLEMS name


CTAMP = ("mirror", "tight", "blocked", "blocked_cost", "dual", "cook")
ROWS = [
    *(
        Row(f"continuous_tamp/{p}", "continuous_tamp", ("-p", p), "examples.pddlstream_tamp", p)
        for p in CTAMP
    ),
    Row("discrete_tamp", "discrete_tamp", (), "examples.pddlstream_discrete_tamp", "shift_one"),
    Row("kuka", "kuka", (), "examples.pddlstream_kuka", "kitchen"),
]

# PDDLStream's example run headless: seeded, its viewer, waits and plan display replaced by no-ops
HEADLESS = r"""
import random, sys
import numpy as np
example, seed, flags = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
random.seed(seed); np.random.seed(seed)
import pddlstream.utils as utils
utils.user_input = lambda *a, **k: None
module = {"continuous_tamp": "examples.continuous_tamp.run", "discrete_tamp": "examples.discrete_tamp.run",
          "kuka": "examples.pybullet.kuka.run"}[example]
run = __import__(module, fromlist=["main"])
for name in ("display_plan", "apply_plan", "draw_state", "user_input", "wait_for_user"):
    if hasattr(run, name):
        setattr(run, name, lambda *a, **k: None)
sys.argv = [module, *flags]
run.main()
"""


def home() -> Path:
    return Path(os.environ.get(HOME_ENV) or DEFAULT_HOME).expanduser()


def python() -> Path:
    return Path(os.environ.get(PYTHON_ENV) or home().parent / "venv" / "bin" / "python").expanduser()


def missing() -> str | None:
    """What this benchmark looks for and does not find (None: PDDLStream can run)."""
    root = home()
    needs = [
        (root / "pddlstream" / "__init__.py", f"a PDDLStream checkout (${HOME_ENV})"),
        (
            root / "downward" / "builds" / "release" / "bin" / "downward",
            "Fast Downward built in the checkout",
        ),
        (python(), f"the Python that runs PDDLStream (${PYTHON_ENV})"),
    ]
    for path, what in needs:
        if not path.exists():
            return f"{what}: {path} does not exist"
    return None


def _timed(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> tuple[float, str, int]:
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else exc.stdout or ""
        return time.perf_counter() - t0, out, -1
    return time.perf_counter() - t0, proc.stdout + proc.stderr, proc.returncode


def run_etamp(row: Row, seed: int, budget: float, folder: Path) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(HERE), HOME_ENV: str(home())}
    out = folder / f"{row.name.replace('/', '-')}-{seed}.json"
    cmd = [sys.executable, "-m", "services.cli", "plan", "--package", row.port, "--problem-name", row.problem]
    cmd += ["--seed", str(seed), "--search-seed", str(seed), "--budget", str(budget), "--out", str(out)]
    wall, text, rc = _timed(cmd, HERE, env, budget + 120)
    valid, issue = False, text.strip()[-300:]
    if rc == 0:
        _, vtext, vrc = _timed([sys.executable, "-m", "services.cli", "validate", str(out)], HERE, env, 300)
        valid, issue = vrc == 0, ("" if vrc == 0 else vtext.strip()[-300:])
    return {
        "system": "etamp",
        "row": row.name,
        "seed": seed,
        "ok": valid,
        "wall_s": round(wall, 3),
        "issue": issue,
    }


def run_pddlstream(row: Row, seed: int, budget: float, folder: Path) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(home())}
    env.pop("PYTHONHOME", None)
    cmd = [str(python()), "-c", HEADLESS, row.example, str(seed), "-a", "adaptive", *row.flags]
    if row.example == "continuous_tamp":
        cmd += ["-t", str(int(budget))]
    work = folder / f"pddlstream-{row.name.replace('/', '-')}-{seed}"  # its temp/ and statistics files
    work.mkdir(parents=True, exist_ok=True)
    wall, text, rc = _timed(cmd, work, env, budget + 60)
    ok = rc == 0 and "Solved: True" in text
    issue = "" if ok else ("timeout" if rc == -1 else text.strip()[-300:])
    return {
        "system": "pddlstream",
        "row": row.name,
        "seed": seed,
        "ok": ok,
        "wall_s": round(wall, 3),
        "issue": issue,
    }


def summary(rows: list[Row], runs: list[dict[str, Any]], rounds: int) -> list[dict[str, Any]]:
    out = []
    for row in rows:
        cell: dict[str, Any] = {"row": row.name}
        for system in ("etamp", "pddlstream"):
            mine = [r for r in runs if r["row"] == row.name and r["system"] == system]
            ok = [r["wall_s"] for r in mine if r["ok"]]
            cell[system] = {
                "ok": len(ok),
                "runs": len(mine),
                "median_s": statistics.median(ok) if ok else None,
            }
        e, p = cell["etamp"], cell["pddlstream"]
        cell["ratio"] = e["median_s"] / p["median_s"] if e["median_s"] and p["median_s"] else None
        cell["met"] = (
            None
            if not p["ok"]
            else e["ok"] == rounds and cell["ratio"] is not None and cell["ratio"] <= TARGET_RATIO
        )
        out.append(cell)
    return out


def _cell(s: dict[str, Any]) -> str:
    return (
        f"{s['ok']}/{s['runs']}, {s['median_s']:.2f} s"
        if s["median_s"] is not None
        else f"{s['ok']}/{s['runs']}"
    )


def table(cells: list[dict[str, Any]], command: str, rounds: int, budget: float, load: list[float]) -> str:
    lines = [
        "# eTAMP and PDDLStream (Adaptive) side by side on PDDLStream's own examples",
        "",
        f"Command: `{command}`",
        "",
        f"{rounds} rounds, alternating per row (eTAMP, then PDDLStream), seed = round; whole processes",
        f"timed from outside; budget {budget:g} s each. eTAMP: a success is a plan `etamp validate` replays",
        "as valid; PDDLStream: its `Solved: True`. Medians over the successes. 'met': eTAMP solved every",
        f"round with a median at most {TARGET_RATIO:g} x PDDLStream's (where PDDLStream solves the row).",
        f"Machine: {os.cpu_count()} cores, load average {load[0]:.1f} at the start and {load[1]:.1f} at the",
        "end (a shared machine: other work ran beside both systems alike).",
        "",
        report.markdown_table(
            ["problem", "PDDLStream Adaptive", "etamp", "etamp / PDDLStream", "met"],
            (
                [
                    *(c["row"], _cell(c["pddlstream"]), _cell(c["etamp"])),
                    f"x{c['ratio']:.2f}" if c["ratio"] is not None else "",
                    {True: "yes", False: "no", None: ""}[c["met"]],
                ]
                for c in cells
            ),
            "lllrl",
        ),
    ]
    return "\n".join(lines) + "\n"


def _port_missing(row: Row) -> str | None:
    """Why the row's port cannot run here (its package is absent), else None."""
    import importlib.util

    return None if importlib.util.find_spec(row.port) else f"no port {row.port}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="etamp bench pddlstream", description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=5, help="rounds, seeds 1..N (default 5)")
    p.add_argument("--budget", type=float, default=60.0, help="budget per run in seconds (default 60)")
    p.add_argument("--rows", nargs="+", help=f"rows (default all: {', '.join(r.name for r in ROWS)})")
    p.add_argument("--out", type=Path, help="results folder (default bench/results/<date>/)")
    args = p.parse_args(argv)
    if args.rounds < 1 or args.budget <= 0:
        p.error("--rounds must be at least 1 and --budget positive")
    why = missing()
    if why is not None:
        print(
            f"etamp bench pddlstream: skipped, no PDDLStream to compare with ({why}). This benchmark uses an"
        )
        print(
            f"existing installation: set {HOME_ENV} to a caelan/pddlstream checkout with Fast Downward built,"
        )
        print(f"and {PYTHON_ENV} to a Python with numpy, scipy and pybullet. It is never a test dependency.")
        return 0
    names = {r.name for r in ROWS}
    unknown = sorted(set(args.rows or ()) - names)
    if unknown:
        p.error(f"unknown rows {', '.join(unknown)}; choose from {', '.join(sorted(names))}")
    rows = [r for r in ROWS if not args.rows or r.name in args.rows]
    skipped = {r.name: why for r in rows if (why := _port_missing(r))}
    rows = [r for r in rows if r.name not in skipped]
    runs: list[dict[str, Any]] = []
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="etamp-bench-pddlstream-") as tmp:
        folder = Path(tmp)
        for seed in range(1, args.rounds + 1):
            for row in rows:
                for system in (run_etamp, run_pddlstream):
                    r = system(row, seed, args.budget, folder)
                    r["load"] = round(os.getloadavg()[0], 2)
                    runs.append(r)
                    print(
                        f"{r['row']:28s} seed {seed} {r['system']:10s} {'ok' if r['ok'] else 'FAILED':6s} "
                        f"{r['wall_s']:7.2f} s {r['issue'][:80] if not r['ok'] else ''}",
                        flush=True,
                    )
    load = [load_start, os.getloadavg()[0]]
    cells = summary(rows, runs, args.rounds)
    command = "etamp bench pddlstream " + " ".join(argv if argv is not None else sys.argv[1:])
    text = table(cells, command.strip(), args.rounds, args.budget, load)
    if skipped:
        text += "\nNot run: " + "; ".join(f"{k} ({v})" for k, v in skipped.items()) + "\n"
    data = {"rows": cells, "runs": runs, "skipped": skipped, "machine": report.machine(), "load": load}
    report.write_table(args.out, "pddlstream", text, data)
    return 0
