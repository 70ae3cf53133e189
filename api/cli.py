"""``etamp serve``: the HTTP job service with its coordinator and workers, in one process tree.

Flags override ``ETAMP_*`` environment variables (see api.settings.Settings). Stopping the service
(Ctrl-C, SIGTERM: ``docker stop``, systemd) stops taking requests, asks running jobs to stop, stops the
local workers and exits; at the next start the jobs it left running are re-queued or marked interrupted
(``--on-restart``), and queued jobs run in their order. Local workers also stop by themselves when the
service is killed outright (``kill -9``).

With ``--db postgresql://...`` the jobs live in a database that any number of ``etamp serve`` replicas and
``etamp coordinator`` processes share (``--coordinators 0``: this process serves HTTP only); without it, in
one SQLite file in ``--data-dir`` that belongs to this service alone.

On an address other than loopback the service refuses to start without an API token (``--token-file`` or
``ETAMP_TOKEN``); with one, every request but the health probes, the docs and the dashboard's files needs it.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import socket
import sys
import time
from pathlib import Path
from typing import Any

import uvicorn

from api.settings import Settings, SettingsError
from services.bus.config import BusSecurity, SecurityError
from services.bus.security_cli import add_security_arguments, security_from_args
from services.coordinator.evaluator_factory import add_worker_grace_argument, worker_grace_option
from services.errors import CliError
from services.jobs.children import stop_children
from services.jobs.db_args import add_db_arguments, open_checked
from services.jobs.runner_protocol import RunnerUnavailable, make_runner_from

log = logging.getLogger("etamp.serve")
GRACEFUL_HTTP_S = 2  # open connections get this long to finish once the service stops (uvicorn: whole s)


class Terminated(BaseException):
    """SIGTERM outside the HTTP server's own handling (while starting, or after it stopped). A
    BaseException like KeyboardInterrupt, so no ``except Exception`` on the way swallows it."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers",
        type=int,
        help="local worker processes (default: CPU count); with --connect, how many remote workers the log "
        "calls ready (the service starts at once and never waits for them)",
    )
    parser.add_argument(
        "--connect", metavar="ENDPOINT", help="use remote workers via this Zenoh router (tcp/HOST:7447)"
    )
    parser.add_argument("--host", help="address to bind (default 127.0.0.1: this machine only)")
    parser.add_argument("--port", type=int, help="TCP port (default 8000; 0 picks a free one)")
    parser.add_argument(
        "--data-dir", type=Path, help="where the job store and recordings live (default ./data)"
    )
    parser.add_argument(
        "--max-running", type=int, help="jobs running at once (default 1); the rest wait in order"
    )
    add_db_arguments(parser, required_hint="; default: DATA_DIR/jobs.sqlite3, owned by this service")
    parser.add_argument(
        "--coordinators",
        type=int,
        choices=(0, 1),
        help="coordinators in this process: 1 (default: it runs jobs) or 0 (HTTP only; `etamp coordinator` "
        "processes on the same --db run them)",
    )
    parser.add_argument(
        "--recordings-dir",
        type=Path,
        metavar="DIR",
        help="where recordings are written and served (default DATA_DIR/recordings); shared with the "
        "coordinators when they run elsewhere",
    )
    parser.add_argument(
        "--lease-s", type=float, help="the coordinator's lease on a running job (default 10 s)"
    )
    parser.add_argument(
        "--max-attempts", type=int, help="starts of a job before a lost coordinator fails it (default 3)"
    )
    parser.add_argument(
        "--on-restart",
        choices=("requeue", "interrupt"),
        help="at start-up, re-run jobs a stopped service left running, or mark them failed (default requeue)",
    )
    parser.add_argument("--deployment", help="Zenoh namespace shared with the workers (default 'default')")
    parser.add_argument(
        "--no-record", dest="record", action="store_const", const=False, help="write no recordings"
    )
    parser.add_argument(
        "--token-file",
        type=Path,
        metavar="FILE",
        help="file holding the API's bearer token (or ETAMP_TOKEN); needed to listen beyond loopback",
    )
    parser.add_argument(
        "--allowed-host",
        dest="allowed_hosts",
        action="append",
        metavar="NAME",
        help="a Host name clients use to reach the service (repeatable; default: loopback names, plus this "
        "machine's names and addresses when --host is not loopback; '*' allows any)",
    )
    parser.add_argument(
        "--runner-factory", metavar="MODULE:FUNC", help=argparse.SUPPRESS
    )  # for tests and tools
    parser.add_argument(
        "--package",
        action="append",
        default=None,
        metavar="MODULE",
        help="allow jobs of this domain package (repeatable; see domains/package.py); local workers serve it",
    )
    parser.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))
    add_worker_grace_argument(parser)
    add_security_arguments(parser)


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from api.app import create_app

    try:
        settings = Settings.load(
            host=args.host,
            port=args.port,
            data_dir=args.data_dir,
            workers=args.workers,
            connect=args.connect,
            max_running=args.max_running,
            on_restart=args.on_restart,
            deployment=args.deployment,
            record=args.record,
            runner_factory=args.runner_factory,
            packages=tuple(args.package) if args.package else None,
            token_file=args.token_file,
            allowed_hosts=tuple(args.allowed_hosts) if args.allowed_hosts else None,
            db=args.db,
            db_password_file=args.db_password_file,
            coordinators=args.coordinators,
            recordings_dir=args.recordings_dir,
            lease_s=args.lease_s,
            max_attempts=args.max_attempts,
        )
        _check_roles(settings, args)
        security = security_from_args(args)
        if settings.coordinators == 0:
            security = BusSecurity()  # no coordinator here: this process never joins the bus
        elif security.enabled and settings.connect is None:
            raise SecurityError(
                "the Zenoh security flags are for --connect (a router); local workers are "
                "admitted with a password made for each start"
            )
        grace = worker_grace_option(args)
    except (SettingsError, SecurityError, ValueError) as exc:
        raise CliError(str(exc)) from None
    if not settings.loopback_only and settings.api_token is None:
        raise CliError(
            f"--host {settings.host} is reachable from other machines and the API has no token: give "
            "--token-file FILE or ETAMP_TOKEN (make one with `etamp certs --out DIR`), "
            "or keep --host 127.0.0.1"
        )
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )

    _check_data_dir(settings)
    sock = _bind(settings.host, settings.port)
    port = sock.getsockname()[1]
    previous = signal.signal(signal.SIGTERM, _raise_terminated)  # until (and after) the server handles it
    runner = None
    try:
        try:
            extra: dict[str, Any] = {"security": security} if security.enabled else {}
            if settings.packages:
                extra["packages"] = settings.packages
            extra.update(grace)
            if settings.coordinators > 0:
                runner = make_runner_from(
                    settings.runner_factory,
                    workers=settings.workers,
                    connect=settings.connect,
                    deployment=settings.deployment,
                    **extra,
                )
        except RunnerUnavailable as exc:
            sock.close()
            raise CliError(str(exc)) from None
        app = create_app(settings, runner)
        config = uvicorn.Config(app, log_level=args.log_level, timeout_graceful_shutdown=GRACEFUL_HTTP_S)
        server = _Server(config)
        shown = "127.0.0.1" if settings.host in ("0.0.0.0", "::") else settings.host
        auth = "token required" if settings.api_token else "no token (loopback only)"
        print(
            f"etamp serve: http://{shown}:{port} (API docs at /docs, {auth}), jobs in "
            f"{settings.db_url.shown if settings.shared_store else settings.db_path}"
            f"{'' if settings.coordinators else ' (HTTP only: coordinators run elsewhere)'}",
            flush=True,
        )
        # uvicorn re-raises the SIGTERM it handled once it stopped gracefully: then we are done
        with contextlib.suppress(Terminated):
            server.run(sockets=[sock])
        return 0 if server.started else 1
    except Terminated:
        print("etamp serve: stopped by SIGTERM while starting", file=sys.stderr)
        return 0
    finally:
        t0 = time.monotonic()
        if runner is not None:
            runner.close()
        stop_children()
        signal.signal(signal.SIGTERM, previous)
        log.info("stopped the workers and helpers in %.1f s", time.monotonic() - t0)


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated()


class _Server(uvicorn.Server):
    """uvicorn's server, ending the event streams first when it stops (an open stream would hold the
    shutdown for the whole graceful timeout)."""

    async def shutdown(self, sockets: Any = None) -> None:
        service = getattr(getattr(self.config.app, "state", None), "service", None)
        if service is not None:
            service.hub.close()
        await super().shutdown(sockets=sockets)


def _check_roles(settings: Settings, args: argparse.Namespace) -> None:
    """What a service on a shared store, or an HTTP-only one, cannot do, said before it starts."""
    if settings.shared_store and args.on_restart is not None:
        raise CliError(
            "--on-restart is for the SQLite store, which only this service uses; "
            "on a shared store a job whose coordinator stopped is re-queued until --max-attempts starts "
            "(--max-attempts 1: failed instead)"
        )
    if settings.coordinators > 0:
        return
    if not settings.shared_store:
        raise CliError(
            "--coordinators 0 leaves nobody to run the jobs of a SQLite store (it belongs to this one "
            "service): give --db postgresql://... shared with `etamp coordinator` processes, or drop "
            "--coordinators 0"
        )
    for flag, value in (
        ("--workers", args.workers),
        ("--connect", args.connect),
        ("--max-running", args.max_running),
    ):
        if value is not None:
            raise CliError(
                f"{flag} is for a coordinator, and --coordinators 0 runs none in this process: "
                f"give it to `etamp coordinator` instead"
            )


def _check_data_dir(settings: Settings) -> None:
    try:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        if settings.record or not settings.coordinators:
            settings.recordings_path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot use --data-dir {settings.data_dir}: {exc.strerror or exc}") from None
    # opening proves the store usable: no other service holds the SQLite file, the database answers
    # and is at this etamp's schema version
    open_checked(settings).close()


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    # accepted sockets inherit it: without it a kept-alive client waits 40 ms per request
    # (Nagle + delayed ACK)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        hint = "choose another with --port" if exc.errno == 98 else "check --host"
        raise CliError(f"cannot listen on {host}:{port}: {exc.strerror}; {hint}") from None
    sock.listen(2048)
    return sock
