"""``etamp bench validate``: how long the independent validator takes per plan, beside the pybullet replay.

For each plan file (default: the real plans in ``tests/validator/fixtures``) both checkers run ``--repeat``
times in this process; the table gives the medians, the states checked and the ratio (independent /
pybullet). ``cold`` is the validator's first call in the process (the URDF and meshes are read then).
Writes ``table.md`` and ``results.json`` to ``bench/results/validate/`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from bench import report

RESULTS = Path(__file__).resolve().parent / "results" / "validate"
FIXTURES = Path(__file__).resolve().parents[1] / "tests" / "validator" / "fixtures"
TARGET_S = {"transport3.json": 2.0}  # issue 15: a transport-3 plan validates in < 2 s


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="etamp bench validate", description=__doc__.splitlines()[0])
    p.add_argument(
        "plans", nargs="*", type=Path, help="plan files (default: tests/validator/fixtures/*.json)"
    )
    p.add_argument("--repeat", type=int, default=5, help="runs per plan and checker (default 5)")
    p.add_argument("--step", type=float, default=0.01, help="interpolation step (default 0.01)")
    p.add_argument("--out", type=Path, default=None, help=f"results directory (default {RESULTS})")
    return p


def _time(fn, plan: dict, step: float, repeat: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeat):
        started = time.perf_counter()
        result = fn(plan, step=step)
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    command = "etamp bench validate " + " ".join(argv if argv is not None else sys.argv[1:])
    plans = args.plans or sorted(FIXTURES.glob("*.json"))
    missing = [str(p) for p in plans if not p.is_file()]
    if missing or args.repeat < 1 or args.step <= 0:
        print(
            "error: "
            f"{'no such plan file: ' + ', '.join(missing) if missing else '--repeat >= 1, --step > 0'}",
            file=sys.stderr,
        )
        return 2
    from domains.pybullet.replay import validate_plan as replay_in_pybullet
    from services.validator import validate_plan

    rows = []
    cold = None
    for path in plans:
        plan = json.loads(path.read_text())
        if cold is None:
            started = time.perf_counter()
            validate_plan(plan, step=args.step)
            cold = time.perf_counter() - started
        ours, rep = _time(validate_plan, plan, args.step, args.repeat)
        theirs, second = _time(replay_in_pybullet, plan, args.step, args.repeat)
        rows.append(
            {
                "plan": path.name,
                "actions": len(plan.get("actions", [])),
                "states": rep.states_checked,
                "valid": rep.ok,
                "pybullet_valid": second.ok,
                "independent_s": ours,
                "pybullet_s": theirs,
                "ratio": ours / theirs if theirs else None,
                "target_s": TARGET_S.get(path.name),
            }
        )
    out = args.out or RESULTS
    out.mkdir(parents=True, exist_ok=True)
    report.write_machine(out / "machine.json")
    header = ["plan", "actions", "states", "valid (independent / pybullet)", "independent (s)"]
    header += ["pybullet replay (s)", "ratio", "target (s)"]
    cells = [
        [
            *(r["plan"], r["actions"], r["states"], f"{r['valid']} / {r['pybullet_valid']}"),
            *(f"{r['independent_s']:.3f}", f"{r['pybullet_s']:.3f}", f"{r['ratio']:.2f}"),
            "" if r["target_s"] is None else f"< {r['target_s']:g}",
        ]
        for r in rows
    ]
    text = (
        f"# Plan validation time\n\nCommand: `{command}`\n\n"
        f"Medians of {args.repeat} runs per plan and checker in one process, step {args.step}; "
        f"the validator's first call in the process (URDF and meshes read) took {cold:.2f} s. "
        "Machine: machine.json.\n\n" + report.markdown_table(header, cells, "lrrlrrrr") + "\n"
    )
    data = {"command": command, "cold_s": cold, "rows": rows}
    report.write_table(out, "table", text, data, data_name="results")
    return 0


if __name__ == "__main__":
    sys.exit(main())
