"""``etamp validate plan.json``: replay a plan file densely in a fresh world; exit 1 if it is invalid."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from services.cli import CliError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", help="plan file written by `etamp plan --out`")
    parser.add_argument(
        "--step", type=float, default=0.01, help="interpolation step in rad / m (default 0.01)"
    )


def run(args: argparse.Namespace) -> int:
    path = Path(args.plan)
    if not path.is_file():
        raise CliError(f"no such plan file: {path}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CliError(f"{path} is not JSON: {exc}") from None
    if args.step <= 0:
        raise CliError("--step must be positive")
    from worker.validate import validate_plan

    report = validate_plan(data, step=args.step)
    print(report.text())
    return 0 if report.ok else 1
