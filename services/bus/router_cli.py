"""``etamp router --listen tcp/0.0.0.0:7447``: a Zenoh session in router mode for multi-host deployments.

A Python session in router mode is all a deployment needs (no separate zenohd binary); workers and the
coordinator connect to it as clients.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help="endpoint to listen on (repeatable; default tcp/0.0.0.0:7447)")


def run(args: argparse.Namespace) -> int:
    from services.bus.config import check_endpoint, router_config
    from services.cli import CliError

    listen = args.listen or ["tcp/0.0.0.0:7447"]
    try:
        for ep in listen:
            check_endpoint(ep)
        config = router_config(listen)
        session = config.open()
    except ValueError as exc:
        raise CliError(str(exc)) from None
    except Exception as exc:  # e.g. address in use: say which and how to fix
        raise CliError(f"cannot listen on {', '.join(listen)}: {exc} (is another router running? pick "
                       "another port with --listen tcp/0.0.0.0:PORT)") from None
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    print(f"etamp router {session.zid()} listening on {', '.join(listen)}", file=sys.stderr, flush=True)
    while not stop.wait(0.5):
        pass
    session.close()
    return 0
