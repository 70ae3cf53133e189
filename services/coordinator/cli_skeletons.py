"""``etamp skeletons``: print the top-k skeletons of a task family or of PDDLStream files.

    etamp skeletons transport --bodies 2 --k 50 --json
    etamp skeletons --domain D.pddl --stream S.pddl --problem P.pddl --k 50 --planner kstar

Exit codes tell a script what happened (:data:`EXIT_CODES`); the message on stderr says why.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from services.planner.skeletons import SymbolicTask

EXIT_OK = 0  # skeletons (all k, or all that exist)
EXIT_NONE = 1  # none exist: the goal is unreachable, proved
EXIT_BAD_INPUT = 2  # bad input: arguments, files, PDDL (what services.cli does for every CliError)
EXIT_TIMEOUT = 3  # out of time (--timeout); any skeletons found are printed
EXIT_LEVEL_LIMIT = 4  # --max-level reached before k skeletons (or any) were found; those found are printed
EXIT_PLANNER = 5  # the top-k planner failed (crashed or rejected the generated task)

EXIT_CODES = {
    EXIT_OK: "skeletons found (k of them, or all that exist)",
    EXIT_NONE: "no skeleton exists: the goal is unreachable (proved)",
    EXIT_BAD_INPUT: "bad input: arguments or PDDL files (the message names the file and line)",
    EXIT_TIMEOUT: "out of time (--timeout); the skeletons found so far are printed",
    EXIT_LEVEL_LIMIT: "--max-level reached with fewer than k skeletons; those found are printed",
    EXIT_PLANNER: "the top-k planner failed",
}
_BY_STATUS = {
    "ok": EXIT_OK,
    "unsolvable": EXIT_NONE,
    "timeout": EXIT_TIMEOUT,
    "level-limit": EXIT_LEVEL_LIMIT,
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = "exit codes:\n" + "\n".join(f"  {code}  {what}" for code, what in EXIT_CODES.items())
    parser.add_argument(
        "family", nargs="?", help="task family (transport, cook, regrasp); or use --domain/--stream/--problem"
    )
    parser.add_argument("--bodies", type=int, default=None, help="number of bodies (body1 is the target)")
    parser.add_argument("--domain", type=Path, help="PDDL domain file (PDDLStream style)")
    parser.add_argument("--stream", type=Path, help="PDDLStream stream declarations")
    parser.add_argument("--problem", type=Path, help="PDDL problem file")
    parser.add_argument(
        "--package",
        metavar="MODULE",
        help="a domain package (its domain and stream files; its "
        "FUNCTIONS give the costs), with --problem [--values]",
    )
    parser.add_argument("--values", type=Path, help="with --package: JSON values of the problem's objects")
    parser.add_argument(
        "--problem-name",
        metavar="NAME",
        help="with --package: a problem of its PROBLEMS (Python (init, goal)) instead of --problem",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="the seed of --problem-name's function (default 0)"
    )
    parser.add_argument("--k", "-k", type=int, default=50, help="number of skeletons (default 50)")
    parser.add_argument(
        "--planner",
        choices=("auto", "symk", "kstar"),
        default="auto",
        help="top-k planner: auto (default: K* while the first greedy plan is short, else SymK), "
        "symk or kstar",
    )
    parser.add_argument(
        "--max-level", type=int, default=8, help="highest optimistic-expansion level (default 8)"
    )
    parser.add_argument("--timeout", type=float, default=60.0, help="time limit in seconds (default 60)")
    parser.add_argument(
        "--optimistic-value",
        action="append",
        default=[],
        metavar="FUNCTION=VALUE",
        help="the value a cost function takes before the streams run (over optimistic objects, or a "
        "stream file's (:function ...) without an implementation); default 1; repeatable",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def parse_optimistic_values(items: list[str]) -> dict[str, float]:
    """``--optimistic-value FUNCTION=VALUE`` items (repeatable) as a dict; a CliError names a bad one."""
    from services.errors import CliError

    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip().lower()
        if not sep or not name:
            raise CliError(f"--optimistic-value {item!r}: expected FUNCTION=VALUE, e.g. Distance=0.5")
        try:
            number = float(value)
        except ValueError:
            raise CliError(f"--optimistic-value {item!r}: {value!r} is not a number") from None
        if not math.isfinite(number) or number < 0:
            raise CliError(f"--optimistic-value {item!r}: the value must be a non-negative number")
        out[name] = number
    return out


def _optimistic_values(items: list[str], task: SymbolicTask) -> dict[str, float]:
    from services.errors import CliError

    declared = (set(task.domain.function_params) | {f.name for f in task.costs.functions}) - {"total-cost"}
    values = parse_optimistic_values(items)
    for item in items:
        name = item.partition("=")[0].strip().lower()
        if name not in declared:
            known = ", ".join(sorted(declared)) or "none"
            raise CliError(
                f"--optimistic-value {item!r}: {name!r} is not a declared function (declared: {known})"
            )
    return values


def _task(args: argparse.Namespace) -> SymbolicTask:
    from services.errors import CliError
    from services.planner.skeletons import PddlSyntaxError, SymbolicTask

    files = (args.domain, args.stream, args.problem)
    try:
        if getattr(args, "package", None):
            return _package_task(args)
        if args.values is not None or args.problem_name is not None:
            raise CliError("--values and --problem-name go with --package MODULE")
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
            raise CliError(
                "name a task family (transport, cook, regrasp) or give --domain/--stream/--problem"
            )
        from domains.families import FAMILIES
        from domains.symbolic import symbolic_task

        if args.family not in FAMILIES:
            raise CliError(f"unknown task family {args.family!r}; choose from {', '.join(FAMILIES)}")
        return symbolic_task(args.family, args.bodies)
    except PddlSyntaxError as exc:
        raise CliError(str(exc)) from None
    except ValueError as exc:
        raise CliError(str(exc)) from None


def _package_task(args: argparse.Namespace) -> SymbolicTask:
    """The symbolic task of a domain package's problem, costs from its FUNCTIONS on the given values."""
    from services import strict_json
    from services.coordinator.problem import JobInputError, prepare_package
    from services.errors import CliError

    if args.family or args.domain or args.stream:
        raise CliError("--package brings its own domain and streams: drop the family, --domain and --stream")
    if args.problem_name is not None:
        if args.problem is not None or args.values is not None:
            raise CliError("--problem-name brings its own problem and values: drop --problem and --values")
        try:
            return prepare_package(
                args.package, None, {}, problem_name=args.problem_name, seed=args.seed
            ).symbolic
        except JobInputError as exc:
            raise CliError(str(exc)) from None
    if args.problem is None or not args.problem.is_file():
        raise CliError("--package needs --problem P.pddl (an existing file) or --problem-name NAME")
    values = {}
    if args.values is not None:
        try:
            values = strict_json.loads(args.values.read_bytes())
        except (OSError, strict_json.JsonInputError) as exc:
            raise CliError(f"cannot read --values {args.values}: {exc}") from None
    try:
        return prepare_package(
            args.package, args.problem.read_text(), values, problem_file=str(args.problem)
        ).symbolic
    except JobInputError as exc:
        raise CliError(str(exc)) from None


def _error(message: str, code: int) -> int:
    print(f"etamp skeletons: error: {message}", file=sys.stderr)
    return code


def run(args: argparse.Namespace) -> int:
    from services.errors import CliError
    from services.planner.skeletons import PddlSyntaxError, PlannerError, top_k_skeletons
    from services.planner.skeletons.costs import UNIT, CostError

    if args.k < 1:
        raise CliError(f"--k must be at least 1, got {args.k}")
    if args.max_level < 0:
        raise CliError(f"--max-level must be at least 0, got {args.max_level}")
    if args.timeout <= 0:
        raise CliError(f"--timeout must be positive, got {args.timeout}")
    task = _task(args)
    task.costs.optimistic.update(_optimistic_values(args.optimistic_value, task))
    for w in task.warnings:
        print(f"etamp skeletons: warning: {w}", file=sys.stderr)
    if task.costs.values is None:
        for fn in task.costs.functions:
            value = task.costs.optimistic.get(fn.name, UNIT)
            print(
                f"etamp skeletons: note: {task.files[1]}:{fn.line}: "
                f"function {fn.name} is computed by the domain's Python functions, not given here: "
                f"costs use its optimistic value {value:g} (--optimistic-value {fn.name}=V to change it)",
                file=sys.stderr,
            )
    try:
        result = top_k_skeletons(
            task, args.k, planner=args.planner, max_level=args.max_level, timeout_s=args.timeout
        )
    except PlannerError as exc:
        return _error(str(exc), EXIT_PLANNER)
    except (CostError, PddlSyntaxError) as exc:  # what only grounding finds (a cost without a value)
        raise CliError(str(exc)) from None
    if args.json:
        data = {
            "task": task.name,
            "planner": result.stats.get("planner", args.planner),
            "k": args.k,
            **result.to_json(),
        }
        print(json.dumps(data, indent=1))
    else:
        t = result.timings
        print(f"{task.name}: {result.status}: {result.message}")
        print(
            f"time: expansion {t['expansion']:.3f} s, top-k {t['topk']:.3f} s, retrace {t['retrace']:.3f} s, "
            f"total {t['total']:.3f} s ({result.stats.get('planner', args.planner)}, level {result.level})"
        )
        for sk in result.skeletons:
            print(f"\nskeleton {sk.index}  cost {sk.cost:g}  level {sk.level}")
            for step in sk.steps:
                print(f"  {step}")
    code = _BY_STATUS.get(result.status, EXIT_PLANNER)
    if (
        code == EXIT_OK and not result.skeletons
    ):  # "ok" always carries skeletons; never report none as success
        code = EXIT_NONE
    if code != EXIT_OK:
        return _error(f"{result.status}: {result.message}", code)
    return EXIT_OK
