"""``etamp worker --connect tcp/host:7447 [--deployment NAME] [--id ID] [--concurrency N]``."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading

from services.bus.config import DEFAULT_ROUTER_ENDPOINT, check_endpoint, worker_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help=f"Zenoh router or coordinator to join (repeatable; default {DEFAULT_ROUTER_ENDPOINT})")
    parser.add_argument("--mode", choices=("client", "peer"), default="client",
                        help="client of a router (default) or peer of a coordinator on loopback")
    parser.add_argument("--deployment", default=os.environ.get("ETAMP_DEPLOYMENT", "default"),
                        help="deployment name (default: $ETAMP_DEPLOYMENT or 'default')")
    parser.add_argument("--id", dest="worker_id", default=None, help="worker id (default: <hostname>-<pid>)")
    parser.add_argument("--concurrency", type=int, default=1,
                        help="evaluations run at once, one thread and world cache each (default 1; threads share "
                             "OMPL's process-global seed, so keep 1 for reproducible motions and scale with processes)")
    parser.add_argument("--max-worlds", type=int, default=4, help="worlds cached per thread (default 4)")
    parser.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    parser.add_argument("--health-check", action="store_true",
                        help="do not serve: exit 0 if a worker of this host is live and answers (container health)")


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

    if args.health_check:
        return health_check(endpoints, args.deployment, args.worker_id)

    # Until it serves, SIGTERM keeps its default (exit at once): opening the session may wait for the router.
    print(f"etamp worker: connecting to {', '.join(endpoints)} (waits until reachable)", file=sys.stderr, flush=True)
    try:
        server.start()
    except ValueError as exc:
        raise CliError(str(exc)) from None
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    print(f"etamp worker {server.worker_id}: deployment {args.deployment!r}, connected to {', '.join(endpoints)}, "
          f"concurrency {args.concurrency}", file=sys.stderr, flush=True)
    while not stop.wait(0.5):
        pass
    server.shutdown()
    return 0


def health_check(endpoints: list[str], deployment: str, worker_id: str | None, timeout_s: float = 5.0) -> int:
    """Exit 0 if this host's worker (``--id``, else any ``<hostname>-*``) holds its token and answers hello."""
    import socket

    from services.bus import codec, keys
    from services.bus.config import BusConfig

    session = BusConfig(mode="client", connect=tuple(endpoints), wait_for_connect=False).open()
    try:
        host = socket.gethostname()
        live = [keys.worker_id_of(str(r.ok.key_expr))
                for r in session.liveliness().get(keys.workers_alive_pattern(deployment), timeout=timeout_s)
                if r.ok is not None]
        mine = [w for w in live if w == worker_id or (worker_id is None and w.startswith(f"{host}-"))]
        for wid in mine:
            for reply in session.get(keys.worker_eval(deployment, wid), payload=codec.HELLO, timeout=timeout_s):
                if reply.ok is not None:
                    print(f"healthy: worker {wid}", file=sys.stderr)
                    return 0
        print(f"unhealthy: no live worker of host {host!r} in deployment {deployment!r}", file=sys.stderr)
        return 1
    finally:
        session.close()
