"""``etamp worker --connect tcp/host:7447 [--deployment NAME] [--id ID] [--concurrency N]``.

A worker stops by itself, as on SIGTERM (it drains first), when the process that started it is gone
(``--parent-pid``: the service's local workers, even after a ``kill -9`` of the service), and exits with
status 3 when it has had no connection to its router or coordinator for ``--router-grace`` seconds (a
supervisor such as compose's restart policy starts it again). It waits as long as its router is not
reachable, but exits at once with status 4 when the router is there and refuses its credentials (or its
TLS CA does not vouch for the router): waiting would not fix that.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
import time
from typing import TYPE_CHECKING

from services.bus.config import (
    DEFAULT_ROUTER_ENDPOINT,
    BusConfig,
    CredentialsRefused,
    SecurityError,
    check_endpoint,
    open_session,
    worker_config,
)
from services.bus.dispatcher import DEFAULT_ROUTER_GRACE_S
from services.bus.security_cli import add_security_arguments, security_from_args

if TYPE_CHECKING:
    from worker.server import WorkerServer

ROUTER_LOST = 3  # exit status: the router stayed unreachable past --router-grace
CREDENTIALS_REFUSED = 4  # exit status: the router refused this worker's credentials (or TLS CA)
WATCH_S = 0.5  # how often the worker looks at its parent and its links (each look costs the idle fleet CPU)
# Zenoh's runtimes (app, acc, tx, rx, net) each have threads of their own; a worker has one link, and a
# message through it woke several of them in turn (5.7 thread wake-ups an evaluation measured on the sleep
# fleet). One thread for all of them: 13% less worker CPU an evaluation at 64 workers. An operator's own
# ZENOH_RUNTIME (its syntax: Zenoh's) wins.
WORKER_RUNTIME = (
    "(app: (worker_threads: 1), acc: (handover: app), tx: (handover: app), rx: (handover: app), "
    "net: (handover: app))"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"Zenoh router or coordinator to join (repeatable; default {DEFAULT_ROUTER_ENDPOINT})",
    )
    parser.add_argument(
        "--mode",
        choices=("client", "peer"),
        default="client",
        help="client of a router (default) or peer of a coordinator on loopback",
    )
    parser.add_argument(
        "--deployment",
        default=os.environ.get("ETAMP_DEPLOYMENT", "default"),
        help="deployment name (default: $ETAMP_DEPLOYMENT or 'default')",
    )
    parser.add_argument("--id", dest="worker_id", default=None, help="worker id (default: <hostname>-<pid>)")
    parser.add_argument(
        "--concurrency",
        type=int,
        default=1,
        help="evaluations run at once, one thread and world cache each (default 1; threads share "
        "OMPL's process-global seed, so keep 1 for reproducible motions and scale with processes)",
    )
    parser.add_argument("--max-worlds", type=int, default=4, help="worlds cached per thread (default 4)")
    parser.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    parser.add_argument(
        "--health-check",
        action="store_true",
        help="do not serve: exit 0 if a worker of this host is live and answers (container health)",
    )
    parser.add_argument(
        "--parent-pid",
        type=int,
        metavar="PID",
        help="stop when process PID is no longer this worker's parent (set by `etamp serve` "
        "for its local workers)",
    )
    parser.add_argument(
        "--package",
        action="append",
        default=[],
        metavar="MODULE",
        help="also serve this domain package (repeatable; packages registered under the "
        "etamp.domains entry points are served anyway)",
    )
    parser.add_argument(
        "--router-grace",
        type=float,
        default=DEFAULT_ROUTER_GRACE_S,
        metavar="SECONDS",
        help=f"exit with status {ROUTER_LOST} after this long without a connection to the router "
        f"or coordinator (default {DEFAULT_ROUTER_GRACE_S:g}; a pool waits twice the default for workers "
        "before it fails what waits)",
    )
    add_security_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from services.errors import CliError
    from worker.server import WorkerServer

    logging.basicConfig(
        level=args.log_level, stream=sys.stderr, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    os.environ.setdefault("ZENOH_RUNTIME", WORKER_RUNTIME)  # read when the first session opens
    endpoints = args.connect or [DEFAULT_ROUTER_ENDPOINT]
    try:
        for ep in endpoints:
            check_endpoint(ep)
        if args.concurrency < 1 or args.max_worlds < 1:
            raise ValueError("--concurrency and --max-worlds must be at least 1")
        if not args.router_grace > 0:
            raise ValueError(
                f"--router-grace must be a positive number of seconds, got {args.router_grace:g}"
            )
        if args.parent_pid is not None and args.parent_pid < 1:
            raise ValueError(f"--parent-pid must be a process id, got {args.parent_pid}")
        security = security_from_args(args)
        config = worker_config(endpoints, mode=args.mode, security=security)
        config.to_zenoh()  # reject bad security settings here, not after waiting for the router
        packages = served_packages(args.package)
        server = WorkerServer(
            config,
            deployment=args.deployment,
            worker_id=args.worker_id,
            concurrency=args.concurrency,
            max_worlds=args.max_worlds,
            packages=packages,
        )
    except (SecurityError, ValueError) as exc:
        raise CliError(str(exc)) from None
    if args.parent_pid is not None and os.getppid() != args.parent_pid:
        print(
            f"etamp worker: process {args.parent_pid} that started this worker is gone; not starting",
            file=sys.stderr,
        )
        return 0

    if args.health_check:
        return health_check(config, args.deployment, args.worker_id)

    # Until it serves, SIGTERM keeps its default (exit at once): opening the session may wait for the router.
    print(
        f"etamp worker: connecting to {', '.join(endpoints)} (waits until reachable)",
        file=sys.stderr,
        flush=True,
    )
    _warn_role(security.user)
    try:
        session = open_session(config, on_wait=lambda msg: print(f"etamp worker: {msg}", file=sys.stderr))
    except CredentialsRefused as exc:
        print(
            f"etamp worker: error: refused: {exc}; exiting with status {CREDENTIALS_REFUSED}",
            file=sys.stderr,
            flush=True,
        )
        return CREDENTIALS_REFUSED
    try:
        server.start(session)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    print(
        f"etamp worker {server.worker_id}: deployment {args.deployment!r}, "
        f"connected to {', '.join(endpoints)}, concurrency {args.concurrency}",
        file=sys.stderr,
        flush=True,
    )
    code = watch(
        server, stop, parent_pid=args.parent_pid, router_grace_s=args.router_grace, endpoints=endpoints
    )
    server.shutdown(timeout_s=10.0 if code == 0 else 2.0)
    return code


def _warn_role(user: str | None) -> None:
    """A router binds users to roles by name (services/bus/roles.py): say so before waiting in vain."""
    from services.bus.roles import WORKER, role_of

    if user is not None and role_of(user) != WORKER:
        print(
            f"etamp worker: warning: Zenoh user {user!r} is not a worker's: a router started with "
            "--zenoh-users admits it as a coordinator and drops what a worker declares (use the worker "
            "user, e.g. --zenoh-user worker --zenoh-password-file certs/worker.password)",
            file=sys.stderr,
            flush=True,
        )


def served_packages(named: list[str]) -> list[str]:
    """The domain packages this worker serves: ``--package`` ones and the registered ones, each loaded now so
    a package that cannot be imported stops the worker with its reason instead of failing jobs later."""
    from domains.package import allow_list, load

    names = allow_list(named)
    for name in names:
        load(name)  # PackageError (a ValueError) says what is wrong
    return names


def watch(
    server: WorkerServer,
    stop: threading.Event,
    *,
    parent_pid: int | None,
    router_grace_s: float,
    endpoints: list[str],
) -> int:
    """Serve until a signal (0), the parent's death (0) or the router's absence past the grace (3)."""
    lost_since: float | None = None
    while not stop.wait(WATCH_S):
        if parent_pid is not None and os.getppid() != parent_pid:
            print(
                f"etamp worker: process {parent_pid} that started this worker is gone; stopping",
                file=sys.stderr,
                flush=True,
            )
            return 0
        if server.connected():
            lost_since = None
        elif lost_since is None:
            lost_since = time.monotonic()
        elif time.monotonic() - lost_since > router_grace_s:
            print(
                f"etamp worker: error: no connection to {', '.join(endpoints)} for {router_grace_s:g} s; "
                f"exiting with status {ROUTER_LOST} (raise --router-grace to wait longer)",
                file=sys.stderr,
                flush=True,
            )
            return ROUTER_LOST
    return 0


def health_check(config: BusConfig, deployment: str, worker_id: str | None, timeout_s: float = 5.0) -> int:
    """Exit 0 if this host's worker (``--id``, else any ``<hostname>-*``)
    holds its token and answers hello."""
    import dataclasses
    import secrets
    import socket

    from services.bus import codec, keys

    probe = dataclasses.replace(config, lease_ms=None, wait_for_connect=False)
    session = probe.open()
    try:
        host = socket.gethostname()
        live = [
            keys.worker_id_of(str(r.ok.key_expr))
            for r in session.liveliness().get(keys.workers_alive_pattern(deployment), timeout=timeout_s)
            if r.ok is not None
        ]
        mine = [w for w in live if w == worker_id or (worker_id is None and w.startswith(f"{host}-"))]
        for wid in mine:
            for reply in session.get(
                keys.worker_eval(deployment, wid),
                payload=codec.hello_request(f"health-{secrets.token_hex(3)}"),
                timeout=timeout_s,
            ):
                if reply.ok is not None:
                    print(f"healthy: worker {wid}", file=sys.stderr)
                    return 0
        print(f"unhealthy: no live worker of host {host!r} in deployment {deployment!r}", file=sys.stderr)
        return 1
    finally:
        session.close()
