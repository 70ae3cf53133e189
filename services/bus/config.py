"""Zenoh session configuration for the three roles: router, coordinator (pool side) and worker.

Every endpoint is explicit and multicast scouting is off, so a session only ever talks to the addresses it
was given (loopback by default). Workers set a short link lease so that a hung or unplugged worker's
liveliness token disappears in about 2 s instead of Zenoh's default 10 s.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import zenoh

Mode = Literal["peer", "client", "router"]
DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
WORKER_LEASE_MS = 2000


@dataclass(frozen=True)
class BusConfig:
    """What a Zenoh session needs: its mode and its explicit endpoints."""

    mode: Mode = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    lease_ms: int | None = None  # transport/link/tx/lease; None: Zenoh's default (10 s)
    wait_for_connect: bool = True  # a client that starts before its router waits for it
    extra: dict[str, object] = field(default_factory=dict)  # more json5 settings, key path -> value

    def to_zenoh(self) -> zenoh.Config:
        for ep in (*self.connect, *self.listen):
            check_endpoint(ep)
        if self.mode == "client" and not self.connect:
            raise ValueError("a client session needs --connect ENDPOINT (e.g. tcp/127.0.0.1:7447)")
        c = zenoh.Config()
        c.insert_json5("mode", json.dumps(self.mode))
        c.insert_json5("scouting/multicast/enabled", "false")
        c.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        c.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        if self.wait_for_connect and self.connect:
            # -1: retry forever (a container may start before the router); per mode in Zenoh 1.x
            c.insert_json5("connect/timeout_ms", json.dumps({"router": -1, "peer": -1, "client": -1}))
        if self.lease_ms is not None:
            c.insert_json5("transport/link/tx/lease", str(int(self.lease_ms)))
        for key, value in self.extra.items():
            c.insert_json5(key, json.dumps(value))
        return c

    def open(self) -> zenoh.Session:
        return zenoh.open(self.to_zenoh())


def check_endpoint(endpoint: str) -> str:
    """``tcp/host:port`` (or udp/quic/tls/unixsock-stream); raise ValueError with an example otherwise."""
    proto, sep, rest = endpoint.partition("/")
    ok = bool(sep) and proto in ("tcp", "udp", "tls", "quic", "unixsock-stream", "ws") and bool(rest)
    if ok and proto != "unixsock-stream":
        host, colon, port = rest.rpartition(":")
        ok = bool(colon) and bool(host) and port.isdigit() and 0 <= int(port) < 65536
    if not ok:
        raise ValueError(f"invalid Zenoh endpoint {endpoint!r}: expected e.g. tcp/127.0.0.1:7447 or tcp/router:7447")
    return endpoint


def router_config(listen: Sequence[str] = ("tcp/0.0.0.0:7447",)) -> BusConfig:
    return BusConfig(mode="router", listen=tuple(listen), wait_for_connect=False)


def coordinator_config(connect: Sequence[str] = (), listen: Sequence[str] = ()) -> BusConfig:
    """Client of a router when ``connect`` is given, else a loopback peer that local workers connect to."""
    if connect:
        return BusConfig(mode="client", connect=tuple(connect))
    return BusConfig(mode="peer", listen=tuple(listen) or (f"tcp/127.0.0.1:{free_port()}",), wait_for_connect=False)


def worker_config(connect: Sequence[str], mode: Mode = "client") -> BusConfig:
    """A worker dials out only (no listening socket) and uses a short lease so a hang is seen in ~2 s."""
    if not connect:
        raise ValueError("a worker needs --connect ENDPOINT (a router or a coordinator), e.g. tcp/127.0.0.1:7447")
    if mode == "router":
        raise ValueError("a worker runs as client or peer, not router (start `etamp router` for that)")
    return BusConfig(mode=mode, connect=tuple(connect), lease_ms=WORKER_LEASE_MS)


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free now (for tests and the embedded default)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def listen_endpoint(session_config: BusConfig) -> str:
    """The first listen endpoint of a config, to tell local workers where to connect."""
    if not session_config.listen:
        raise ValueError("this session does not listen; workers must connect to its router instead")
    ep = session_config.listen[0]
    return ep.replace("0.0.0.0", "127.0.0.1")
