"""``etamp skeletons``: print the top-k skeletons of a task family or of PDDLStream files.

    etamp skeletons transport --bodies 2 --k 50 --json
    etamp skeletons --domain D.pddl --stream S.pddl --problem P.pddl --k 50 --planner kstar
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("family", nargs="?", help="task family (transport, cook, regrasp); or use --domain/--stream/--problem")
    parser.add_argument("--bodies", type=int, default=None, help="number of bodies (body1 is the target)")
    parser.add_argument("--domain", type=Path, help="PDDL domain file (PDDLStream style)")
    parser.add_argument("--stream", type=Path, help="PDDLStream stream declarations")
    parser.add_argument("--problem", type=Path, help="PDDL problem file")
    parser.add_argument("--k", "-k", type=int, default=50, help="number of skeletons (default 50)")
    parser.add_argument("--planner", choices=("symk", "kstar"), default="symk", help="top-k planner (default symk)")
    parser.add_argument("--max-level", type=int, default=8, help="highest optimistic-expansion level (default 8)")
    parser.add_argument("--timeout", type=float, default=60.0, help="time limit in seconds (default 60)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def _task(args: argparse.Namespace):
    from services.cli import CliError
    from services.planner.skeletons import PddlSyntaxError, SymbolicTask

    files = (args.domain, args.stream, args.problem)
    try:
        if any(files):
            if args.family:
                raise CliError("give either a family or --domain/--stream/--problem, not both")
            if not all(files):
                raise CliError("--domain, --stream and --problem go together; give all three")
            for f in files:
                if not f.is_file():
                    raise CliError(f"{f}: no such file")
            return SymbolicTask.from_files(*files)
        if not args.family:
            raise CliError("name a task family (transport, cook, regrasp) or give --domain/--stream/--problem")
        from domains.symbolic import FAMILIES, symbolic_task

        if args.family not in FAMILIES:
            raise CliError(f"unknown task family {args.family!r}; choose from {', '.join(FAMILIES)}")
        return symbolic_task(args.family, args.bodies)
    except PddlSyntaxError as exc:
        raise CliError(str(exc)) from None
    except ValueError as exc:
        raise CliError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    from services.cli import CliError
    from services.planner.skeletons import PlannerError, top_k_skeletons

    if args.k < 1:
        raise CliError(f"--k must be at least 1, got {args.k}")
    if args.max_level < 0:
        raise CliError(f"--max-level must be at least 0, got {args.max_level}")
    if args.timeout <= 0:
        raise CliError(f"--timeout must be positive, got {args.timeout}")
    task = _task(args)
    for w in task.warnings:
        print(f"etamp skeletons: warning: {w}", file=sys.stderr)
    try:
        result = top_k_skeletons(task, args.k, planner=args.planner, max_level=args.max_level, timeout_s=args.timeout)
    except PlannerError as exc:
        raise CliError(str(exc)) from None
    if args.json:
        data = {"task": task.name, "planner": args.planner, "k": args.k, **result.to_json()}
        print(json.dumps(data, indent=1))
    else:
        t = result.timings
        print(f"{task.name}: {result.status}: {result.message}")
        print(f"time: expansion {t['expansion']:.3f} s, top-k {t['topk']:.3f} s, retrace {t['retrace']:.3f} s, "
              f"total {t['total']:.3f} s ({args.planner}, level {result.level})")
        for sk in result.skeletons:
            print(f"\nskeleton {sk.index}  cost {sk.cost:g}  level {sk.level}")
            for step in sk.steps:
                print(f"  {step}")
    if not result.skeletons:
        raise CliError(f"{result.status}: {result.message}")
    return 0
