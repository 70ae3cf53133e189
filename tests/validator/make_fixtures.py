"""Regenerate the real plan files the validator's tests mutate: ``python -m tests.validator.make_fixtures``.

Each is planned by the real planner (`etamp plan`: SymK, PW-UCT, pybullet + OMPL streams) and must be
accepted by the independent validator; the mutation table (test_mutations.py) breaks them one fault at a time.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from services.cli import main as etamp

HERE = Path(__file__).resolve().parent / "fixtures"
PLANS = {  # file -> `etamp plan` arguments
    "transport3.json": ["transport", "--bodies", "3", "--seed", "0"],
    "cook1.json": ["cook", "--bodies", "1", "--seed", "0"],
    "regrasp.json": ["regrasp", "--seed", "0"],
}


def main() -> int:
    from services.validator import validate_plan

    HERE.mkdir(exist_ok=True)
    for name, args in PLANS.items():
        out = HERE / name
        if etamp(["plan", *args, "--budget", "120", "--out", str(out)]) != 0:
            print(f"planning {name} failed", file=sys.stderr)
            return 1
        plan = json.loads(out.read_text())
        plan["stats"] = {}  # search statistics are not needed to replay; keep the fixtures small
        out.write_text(json.dumps(plan, separators=(",", ":")))
        report = validate_plan(plan)
        print(name, report.text().splitlines()[0])
        if not report.ok:
            print(report.text(), file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
