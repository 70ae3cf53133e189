"""``etamp router [--listen tcp/127.0.0.1:7447]``: a Zenoh session in router mode for multi-host deployments.

A Python session in router mode is all a deployment needs (no separate zenohd binary); workers and the
coordinator connect to it as clients. It listens on loopback unless told otherwise: to serve other hosts,
listen on their network with TLS and a users file, e.g. ``--listen tls/0.0.0.0:7447 --tls-cert router.pem
--tls-key router.key --zenoh-users users.txt`` (``etamp certs`` makes all three).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from services.bus.config import DEFAULT_ROUTER_LISTEN
from services.bus.security_cli import add_security_arguments, security_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {DEFAULT_ROUTER_LISTEN}: this machine only)",
    )
    add_security_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from services.bus.config import SecurityError, check_endpoint, router_config
    from services.errors import CliError

    listen = args.listen or [DEFAULT_ROUTER_LISTEN]
    try:
        for ep in listen:
            check_endpoint(ep)
        security = security_from_args(args)
        config = router_config(listen, security=security)
        config.to_zenoh()
    except (SecurityError, ValueError) as exc:
        raise CliError(str(exc)) from None
    try:
        session = config.open()
    except Exception as exc:  # e.g. address in use: say which and how to fix
        raise CliError(
            f"cannot listen on {', '.join(listen)}: {exc} (is another router running? pick "
            "another port with --listen tcp/127.0.0.1:PORT)"
        ) from None
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    open_to_others = [ep for ep in listen if not _loopback(ep)]
    if open_to_others and security.users_file is None and security.config_file is None:
        print(
            f"etamp router: warning: {', '.join(open_to_others)} is reachable from other machines and admits "
            "anyone (give --zenoh-users FILE, and TLS with --tls-cert/--tls-key)",
            file=sys.stderr,
            flush=True,
        )
    print(f"etamp router {session.zid()} listening on {', '.join(listen)}", file=sys.stderr, flush=True)
    while not stop.wait(0.5):
        pass
    session.close()
    return 0


def _loopback(endpoint: str) -> bool:
    host = endpoint.partition("/")[2].rpartition(":")[0].strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")
