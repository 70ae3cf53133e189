"""``etamp bench [NAME] ...``: each benchmark is ``bench/<name>.py`` with ``main(argv) -> int``."""

from __future__ import annotations

import argparse
import importlib
import pkgutil

import bench


def available() -> list[str]:
    return sorted(
        m.name
        for m in pkgutil.iter_modules(bench.__path__)
        if m.name not in ("cli", "common", "runs", "report", "pgcluster", "packages")
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "name",
        nargs="?",
        default="plan",
        help=f"benchmark to run (default: plan); one of: {', '.join(available())}",
    )
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="arguments for that benchmark")
    # `etamp bench --suite paper [options]`: argparse rejects unknown options before a positional, so the
    # suite option swallows everything after it and is handed to bench/paper.py unchanged.
    parser.add_argument(
        "--suite", nargs=argparse.REMAINDER, metavar="paper ...", help="run a suite: --suite paper [options]"
    )


def run(args: argparse.Namespace) -> int:
    from services.errors import CliError

    rest = list(args.rest)
    name = args.name
    if args.suite is not None:
        if not args.suite or args.suite[0] != "paper":
            raise CliError("unknown suite; use --suite paper")
        name, rest = "paper", ["--suite", *args.suite]
    if name.startswith("-"):  # `etamp bench --suite paper`: options of the default benchmark
        rest.insert(0, name)
        name = "paper" if "--suite" in rest else "plan"
    if name not in available():
        raise CliError(f"unknown benchmark {name!r}; choose from {', '.join(available())}")
    return int(importlib.import_module(f"bench.{name}").main(rest) or 0)
