"""The ``etamp`` command: one entry point, subcommands implemented in the module that owns them.

Each subcommand module exposes ``add_arguments(parser)`` and ``run(args) -> int``; it is imported only when
its subcommand runs, so ``etamp --help`` stays fast and a missing optional part never breaks the others.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from services.errors import CliError

__all__ = ["COMMANDS", "CliError", "main"]

# subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "skeletons": ("services.coordinator.cli_skeletons", "print the top-k skeletons of a task"),
    "plan": ("services.coordinator.cli_plan", "plan a task end to end and write a plan file"),
    "validate": ("services.coordinator.cli_validate", "check a plan file with the independent validator"),
    "record": ("services.recording.cli", "write a Rerun recording (.rrd) of a plan file"),
    "worker": ("worker.cli", "run a stream-evaluation worker"),
    "router": ("services.bus.router_cli", "run a Zenoh router for multi-host deployments"),
    "certs": ("services.bus.certs_cli", "make the TLS certificates and credentials of a deployment"),
    "serve": ("api.cli", "run the HTTP job service (API, coordinator, local workers)"),
    "coordinator": ("services.jobs.coordinator_cli", "claim and run queued jobs from a shared job store"),
    "db": ("services.jobs.db_cli", "the job store: schema version and migrations"),
    "submit": ("api.client_cli", "submit a job to a running service and follow it"),
    "bench": ("bench.cli", "run a benchmark (etamp bench --help)"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="etamp", description="eTAMP task and motion planning service")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            parser.print_usage(sys.stderr)
            print(
                f"etamp: error: unknown command {argv[0]!r}; choose from {', '.join(COMMANDS)}",
                file=sys.stderr,
            )
            return 2
        parser.print_help()
        return 0
    name = argv[0]
    module = importlib.import_module(COMMANDS[name][0])
    sub = argparse.ArgumentParser(prog=f"etamp {name}", description=COMMANDS[name][1])
    module.add_arguments(sub)
    args = sub.parse_args(argv[1:])
    try:
        return int(module.run(args) or 0)
    except CliError as exc:
        print(f"etamp {name}: error: {exc}", file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
