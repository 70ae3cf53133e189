"""``etamp serve``: the HTTP job service with its coordinator and workers, in one process tree.

Flags override ``ETAMP_*`` environment variables (see api.settings.Settings). Stopping the service
(Ctrl-C, SIGTERM) asks running jobs to stop; at the next start they are re-queued or marked interrupted
(``--on-restart``), and queued jobs run in their order.
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import socket
import sys
from pathlib import Path

from api.runner import RunnerUnavailable, make_runner_from
from api.settings import Settings, SettingsError
from api.store import JobStore, StoreLocked
from services.cli import CliError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--workers", type=int, help="local worker processes (default: CPU count)")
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
        "--runner-factory", metavar="MODULE:FUNC", help=argparse.SUPPRESS
    )  # for tests and tools
    parser.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))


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
        )
    except SettingsError as exc:
        raise CliError(str(exc)) from None
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )

    _check_data_dir(settings)
    sock = _bind(settings.host, settings.port)
    port = sock.getsockname()[1]
    if not _is_loopback(settings.host):
        print(
            f"etamp serve: warning: listening on {settings.host}: the API has no authentication",
            file=sys.stderr,
        )
    try:
        runner = make_runner_from(
            settings.runner_factory,
            workers=settings.workers,
            connect=settings.connect,
            deployment=settings.deployment,
        )
    except RunnerUnavailable as exc:
        sock.close()
        raise CliError(str(exc)) from None
    app = create_app(settings, runner)
    config = uvicorn.Config(app, log_level=args.log_level, timeout_graceful_shutdown=3)
    server = uvicorn.Server(config)
    shown = "127.0.0.1" if settings.host in ("0.0.0.0", "::") else settings.host
    print(f"etamp serve: http://{shown}:{port} (API docs at /docs), jobs in {settings.db_path}", flush=True)
    try:
        server.run(sockets=[sock])
    finally:
        runner.close()
    return 0 if server.started else 1


def _check_data_dir(settings: Settings) -> None:
    try:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        store = JobStore(settings.db_path)  # also proves no other service holds this directory
    except StoreLocked as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        raise CliError(f"cannot use --data-dir {settings.data_dir}: {exc.strerror or exc}") from None
    store.close()


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    # accepted sockets inherit it: without it a kept-alive client waits 40 ms (Nagle + delayed ACK) per request
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        hint = "choose another with --port" if exc.errno == 98 else "check --host"
        raise CliError(f"cannot listen on {host}:{port}: {exc.strerror}; {hint}") from None
    sock.listen(2048)
    return sock


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
