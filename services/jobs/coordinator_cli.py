"""``etamp coordinator --db URL [--connect ROUTER] [--max-running N]``: claim queued jobs from a shared job
store and run them (skeleton stage, search, recording) with the workers of its deployment.

Any number of coordinators, on any hosts, share one PostgreSQL store: each claims jobs with ``SELECT ...
FOR UPDATE SKIP LOCKED``, holds a lease on each job it runs and renews it; the job of a coordinator that
dies is re-queued once its lease runs out and another coordinator runs it (services.jobs.job_queue).
Progress and outcomes go to the store, and the API processes pass them on to their clients; a cancel sent to
any API reaches the coordinator that runs the job.

Without ``--connect`` the coordinator starts ``--workers N`` local worker processes (default: CPU count),
as ``etamp serve`` does; with it, it uses the workers behind that Zenoh router. Recordings go to
``--recordings-dir`` (default DATA_DIR/recordings): a directory the API processes can read too (a shared
volume), since they serve them; the store records which file belongs to which job.

SIGTERM or Ctrl-C: stop claiming, ask the running jobs to stop and give them back to the queue (another
coordinator resumes them at once), stop the local workers, exit 0. With ``--parent-pid`` it also stops
when that process is gone. Exit codes: 2 a usage error, 3 the database cannot be reached, 4 its schema is
not this etamp's (``etamp db migrate``).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from services.bus.config import SecurityError
from services.bus.security_cli import add_security_arguments, security_from_args
from services.coordinator.evaluator_factory import add_worker_grace_argument, worker_grace_option
from services.errors import CliError
from services.jobs.children import stop_children
from services.jobs.db_args import add_db_arguments, open_checked
from services.jobs.runner_protocol import RunnerUnavailable, make_runner_from
from services.jobs.settings import JobSettings, SettingsError

log = logging.getLogger("etamp.coordinator")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_db_arguments(parser, required_hint=" (required: a PostgreSQL URL)")
    parser.add_argument(
        "--connect", metavar="ENDPOINT", help="use the workers behind this Zenoh router (tcp/HOST:7447)"
    )
    parser.add_argument(
        "--workers",
        type=int,
        help="local worker processes (default: CPU count); with --connect, "
        "how many remote workers to wait for before claiming jobs (default 0: none)",
    )
    parser.add_argument("--max-running", type=int, help="jobs this coordinator runs at once (default 1)")
    parser.add_argument("--deployment", help="Zenoh namespace shared with the workers (default 'default')")
    parser.add_argument("--data-dir", type=Path, help="base of the default --recordings-dir (default ./data)")
    parser.add_argument(
        "--recordings-dir",
        type=Path,
        metavar="DIR",
        help="where recordings are written (default DATA_DIR/recordings): a directory the API serves from",
    )
    parser.add_argument(
        "--no-record", dest="record", action="store_const", const=False, help="write no recordings"
    )
    parser.add_argument(
        "--lease-s", type=float, help="lease on a running job, renewed every third (default 10)"
    )
    parser.add_argument(
        "--max-attempts",
        type=int,
        help="starts of a job before one whose coordinator was lost is failed, not re-queued (default 3)",
    )
    parser.add_argument(
        "--id",
        dest="coordinator_id",
        metavar="NAME",
        help="this coordinator's name (default HOST-PID-random; shown in GET /coordinators and on each job)",
    )
    parser.add_argument(
        "--package",
        action="append",
        default=None,
        metavar="MODULE",
        help="a domain package this coordinator runs jobs of (repeatable; see domains/package.py); "
        "its local workers serve it",
    )
    parser.add_argument("--parent-pid", type=int, metavar="PID", help="stop when this process is gone")
    parser.add_argument("--runner-factory", metavar="MODULE:FUNC", help=argparse.SUPPRESS)  # tests and tools
    parser.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))
    add_worker_grace_argument(parser)
    add_security_arguments(parser)


def run(args: argparse.Namespace) -> int:
    try:
        settings = JobSettings.load(
            db=args.db,
            db_password_file=args.db_password_file,
            connect=args.connect,
            workers=args.workers,
            max_running=args.max_running,
            deployment=args.deployment,
            data_dir=args.data_dir,
            recordings_dir=args.recordings_dir,
            record=args.record,
            lease_s=args.lease_s,
            max_attempts=args.max_attempts,
            coordinator_id=args.coordinator_id,
            runner_factory=args.runner_factory,
            packages=tuple(args.package) if args.package else None,
        )
        security = security_from_args(args)
        if security.enabled and settings.connect is None:
            raise SecurityError(
                "the Zenoh security flags are for --connect (a router); local workers are "
                "admitted with a password made for each start"
            )
        grace = worker_grace_option(args)
    except (SettingsError, SecurityError, ValueError) as exc:
        raise CliError(str(exc)) from None
    if settings.db is None:
        raise CliError("give the shared job store: --db postgresql://USER@HOST/DB (or ETAMP_DB)")
    if not settings.shared_store:
        raise CliError(
            f"--db {settings.db} is a SQLite file, which belongs to the one `etamp serve` that opened it; "
            "separate coordinators share a PostgreSQL store: --db postgresql://USER@HOST/DB"
        )
    if args.parent_pid is not None and os.getppid() != args.parent_pid:
        raise CliError(f"process {args.parent_pid} (--parent-pid) is gone; not starting")
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    if settings.record:
        try:
            settings.recordings_path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CliError(
                f"cannot use --recordings-dir {settings.recordings_path}: {exc.strerror or exc}"
            ) from None

    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGTERM, signal.SIGINT)}
    store = open_checked(settings)
    runner = None
    queue = None
    try:
        try:
            extra: dict[str, Any] = {"security": security} if security.enabled else {}
            if settings.packages:
                extra["packages"] = settings.packages
            extra.update(grace)
            # behind a router, --workers would be a number to wait for at start: a coordinator starts at once
            # and uses the workers as they join (/health says when none is live)
            workers = settings.workers if settings.connect is None else (settings.workers or 0)
            runner = make_runner_from(
                settings.runner_factory,
                workers=workers,
                connect=settings.connect,
                deployment=settings.deployment,
                **extra,
            )
        except RunnerUnavailable as exc:
            raise CliError(str(exc)) from None
        from services.jobs.job_queue import queue_from_settings

        queue = queue_from_settings(store, runner, settings)
        queue.start()
        shown = (
            settings.connect
            or f"{settings.workers if settings.workers is not None else os.cpu_count()} local"
        )
        print(
            f"etamp coordinator {queue.id}: running up to {settings.max_running} job(s) at once from "
            f"{store.where}, workers: {shown}, lease {settings.lease_s:g} s",
            flush=True,
        )
        while not stop.wait(0.5):
            if args.parent_pid is not None and os.getppid() != args.parent_pid:
                log.warning("process %d that started this coordinator is gone; stopping", args.parent_pid)
                break
        print("etamp coordinator: stopping (running jobs go back to the queue)", file=sys.stderr, flush=True)
        return 0
    finally:
        t0 = time.monotonic()
        if queue is not None:
            queue.stop(settings.shutdown_grace_s)
        if runner is not None:
            runner.close()
        store.close()
        stop_children()
        for sig, handler in previous.items():
            with contextlib.suppress(ValueError, TypeError):
                signal.signal(sig, handler)
        log.info("stopped in %.1f s", time.monotonic() - t0)
