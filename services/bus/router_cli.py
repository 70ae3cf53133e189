"""``etamp router [--listen tcp/127.0.0.1:7447]``: a Zenoh session in router mode for multi-host deployments.

A Python session in router mode is all a deployment needs (no separate zenohd binary); workers and the
coordinator connect to it as clients. It listens on loopback unless told otherwise. To serve other hosts it
needs TLS and a users file, e.g. ``--listen tls/0.0.0.0:7447 --tls-cert router.pem --tls-key router.key
--zenoh-users users.txt`` (``etamp certs`` makes all three), and refuses to start without them unless given
``--insecure``, as ``etamp serve`` refuses an open HTTP port without a token. With a users file each user is
bound to its role (services/bus/roles.py): a worker's password makes a worker, any other a coordinator.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from typing import TYPE_CHECKING

from services.bus.config import DEFAULT_ROUTER_LISTEN
from services.bus.security_cli import add_security_arguments, security_from_args

if TYPE_CHECKING:
    import zenoh

    from services.bus.config import BusSecurity

ENCRYPTED = ("tls", "quic")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {DEFAULT_ROUTER_LISTEN}: this machine only)",
    )
    parser.add_argument(
        "--insecure",
        action="store_true",
        help="listen off loopback without TLS and a users file (anyone who reaches the port can join as a "
        "worker or read job scenes): for an isolated network only",
    )
    add_security_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from services.bus.config import SecurityError, check_endpoint, router_config
    from services.bus.roles import access_control, users_of
    from services.errors import CliError

    listen = args.listen or [DEFAULT_ROUTER_LISTEN]
    try:
        for ep in listen:
            check_endpoint(ep)
        security = security_from_args(args)
        config = router_config(listen, security=security)
        zconfig = config.to_zenoh()
        open_to_others = [ep for ep in listen if not _loopback(ep)]
        unprotected = _unprotected(open_to_others, security, zconfig)
        if unprotected and not args.insecure:
            raise CliError(
                f"{', '.join(open_to_others)} is reachable from other machines but {unprotected}: anyone who "
                "reaches it could join as a worker and read job scenes. Listen on tls/HOST:PORT with "
                "--tls-cert/--tls-key and --zenoh-users FILE (`etamp certs --out DIR` makes them), keep "
                f"the default {DEFAULT_ROUTER_LISTEN}, or give --insecure on a network you trust"
            )
        if security.users_file is not None and not _has_access_control(zconfig):
            users = users_of(security.users_file)
            zconfig.insert_json5("access_control", json.dumps(access_control(users)))
    except (SecurityError, ValueError, OSError) as exc:
        raise CliError(str(exc)) from None
    try:
        import zenoh

        session = zenoh.open(zconfig)
    except Exception as exc:  # e.g. address in use: say which and how to fix
        raise CliError(
            f"cannot listen on {', '.join(listen)}: {exc} (is another router running? pick "
            "another port with --listen tcp/127.0.0.1:PORT)"
        ) from None
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    if unprotected:
        print(
            f"etamp router: warning (--insecure): {', '.join(open_to_others)} is reachable from other "
            "machines and admits anyone (give --zenoh-users FILE, and TLS with --tls-cert/--tls-key)",
            file=sys.stderr,
            flush=True,
        )
    print(f"etamp router {session.zid()} listening on {', '.join(listen)}", file=sys.stderr, flush=True)
    while not stop.wait(0.5):
        pass
    session.close()
    return 0


def _unprotected(open_to_others: list[str], security: BusSecurity, zconfig: zenoh.Config) -> str | None:
    """What an endpoint reachable from other machines lacks (None: encrypted and authenticated)."""
    if not open_to_others:
        return None
    plain = [ep for ep in open_to_others if ep.partition("/")[0] not in ENCRYPTED]
    users = security.users_file is not None or bool(_get(zconfig, "transport/auth/usrpwd/dictionary_file"))
    missing = []
    if plain:
        missing.append(f"{', '.join(plain)} is not encrypted (tls/)")
    if not users:
        missing.append("no --zenoh-users file says who may join")
    return " and ".join(missing) or None


def _has_access_control(zconfig: zenoh.Config) -> bool:
    return bool(_get(zconfig, "access_control/enabled"))


def _get(zconfig: zenoh.Config, key: str) -> object:
    """A value of the effective configuration (None where unset)."""
    try:
        return json.loads(zconfig.get_json(key))
    except Exception:
        return None


def _loopback(endpoint: str) -> bool:
    host = endpoint.partition("/")[2].rpartition(":")[0].strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")
