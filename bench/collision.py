"""``etamp bench collision``: the planner's pybullet collision check, with the scene's floor and without.

``World.collision()`` at ``--confs`` random arm configurations (the mobile base parked beside the start),
for each task with the floor plane and with ``floor: null``, in one process; the ratio says what the floor
costs. Writes ``table.md`` and ``results.json`` to ``bench/results/collision/`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from bench import report

RESULTS = Path(__file__).resolve().parent / "results" / "collision"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="etamp bench collision", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["transport-3", "cook-3", "regrasp"], metavar="TASK")
    p.add_argument("--confs", type=int, default=3000, help="configurations per measurement (default 3000)")
    p.add_argument("--repeats", type=int, default=3, help="measurements per setting (default 3)")
    p.add_argument("--out", type=Path, default=None, help=f"results directory (default {RESULTS})")
    return p


def _rate(world, confs: list[list[float]]) -> tuple[float, int]:
    hits = 0
    started = time.perf_counter()
    for q in confs:
        world.set_conf(q)
        hits += world.collision() is not None
    return len(confs) / (time.perf_counter() - started), hits


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    command = "etamp bench collision " + " ".join(argv if argv is not None else sys.argv[1:])
    import numpy as np

    from bench.runs import parse_task
    from domains.pybullet.world import World
    from domains.registry import make_scene

    rows = []
    for name in args.tasks:
        task = parse_task(name)
        scene = make_scene(task.family, task.bodies, 0)
        worlds = {"floor": World(scene), "no floor": World(scene.model_copy(update={"floor": None}))}
        rng = np.random.default_rng(0)
        w = worlds["floor"]
        base = [0.2, 0.1, 0.3] if w.mobile else []
        confs = [base + list(rng.uniform(w.lower, w.upper)) for _ in range(args.confs)]
        rates: dict[str, list[float]] = {k: [] for k in worlds}
        hits: dict[str, int] = {}
        for _ in range(args.repeats):  # alternate the settings so that load changes hit both
            for k, world in worlds.items():
                r, hits[k] = _rate(world, confs)
                rates[k].append(r)
        for world in worlds.values():
            world.close()
        med = {k: statistics.median(v) for k, v in rates.items()}
        rows.append(
            {
                "task": name,
                "checks_per_s_floor": med["floor"],
                "checks_per_s_no_floor": med["no floor"],
                "ratio": med["floor"] / med["no floor"],
                "rejected_floor": hits["floor"],
                "rejected_no_floor": hits["no floor"],
                "confs": args.confs,
            }
        )
    out = args.out or RESULTS
    out.mkdir(parents=True, exist_ok=True)
    report.write_machine(out / "machine.json")
    table = report.markdown_table(
        ["task", "checks/s with the floor", "without", "ratio", "configurations rejected (with / without)"],
        (
            [
                r["task"],
                f"{r['checks_per_s_floor']:.0f}",
                f"{r['checks_per_s_no_floor']:.0f}",
                f"{r['ratio']:.2f}",
                f"{r['rejected_floor']} / {r['rejected_no_floor']} of {r['confs']}",
            ]
            for r in rows
        ),
        "lrrrr",
    )
    text = (
        f"# Collision check cost of the floor\n\nCommand: `{command}`\n\n"
        f"Median of {args.repeats} sweeps over the same {args.confs} random configurations per setting, "
        "in one process. Machine: machine.json.\n\n" + table + "\n"
    )
    report.write_table(out, "table", text, {"command": command, "rows": rows}, data_name="results")
    return 0


if __name__ == "__main__":
    sys.exit(main())
