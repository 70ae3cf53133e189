"""``etamp worker --connect tcp/host:7447 [--deployment NAME] [--id ID] [--concurrency N]``."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading

from services.bus.config import DEFAULT_ROUTER_ENDPOINT, check_endpoint, worker_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help=f"Zenoh router or coordinator to join (repeatable; default {DEFAULT_ROUTER_ENDPOINT})")
    parser.add_argument("--mode", choices=("client", "peer"), default="client",
                        help="client of a router (default) or peer of a coordinator on loopback")
    parser.add_argument("--deployment", default="default", help="deployment name (default: default)")
    parser.add_argument("--id", dest="worker_id", default=None, help="worker id (default: <hostname>-<pid>)")
    parser.add_argument("--concurrency", type=int, default=1,
                        help="evaluations run at once, one thread and world cache each (default 1)")
    parser.add_argument("--max-worlds", type=int, default=4, help="worlds cached per thread (default 4)")
    parser.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))


def run(args: argparse.Namespace) -> int:
    from services.cli import CliError
    from worker.server import WorkerServer

    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    endpoints = args.connect or [DEFAULT_ROUTER_ENDPOINT]
    try:
        for ep in endpoints:
            check_endpoint(ep)
        if args.concurrency < 1 or args.max_worlds < 1:
            raise ValueError("--concurrency and --max-worlds must be at least 1")
        server = WorkerServer(worker_config(endpoints, mode=args.mode), deployment=args.deployment,
                              worker_id=args.worker_id, concurrency=args.concurrency, max_worlds=args.max_worlds)
    except ValueError as exc:
        raise CliError(str(exc)) from None

    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    server.start()
    print(f"etamp worker {server.worker_id}: deployment {args.deployment!r}, connected to {', '.join(endpoints)}, "
          f"concurrency {args.concurrency}", file=sys.stderr, flush=True)
    while not stop.wait(0.5):
        pass
    server.shutdown()
    return 0
