"""Zenoh session configuration for the three roles: router, coordinator (pool side) and worker.

Every endpoint is explicit and multicast scouting is off, so a session only ever talks to the addresses it
was given (loopback by default). Workers set a short link lease so that a hung or unplugged worker's
liveliness token disappears in about 2 s instead of Zenoh's default 10 s.

:class:`BusSecurity` adds what keeps strangers out of a deployment: TLS on the links (``tls/host:port``
endpoints; the router presents a certificate, the others check it against a CA) and Zenoh's user/password
authentication (a listening node admits only the users of its dictionary file). A Zenoh json5 file given
with ``--zenoh-config`` is the starting point of a session's configuration; the explicit settings here are
written over it.
"""

from __future__ import annotations

import json
import logging
import os
import secrets
import shutil
import socket
import ssl
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import zenoh

Mode = Literal["peer", "client", "router"]
DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_ROUTER_LISTEN = "tcp/127.0.0.1:7447"  # loopback unless told: a router on 0.0.0.0 is a choice
WORKER_LEASE_MS = 2000
PROTOCOLS = ("tcp", "udp", "tls", "quic", "unixsock-stream", "ws")
LOCAL_WORKER_USER = "local-worker"


log = logging.getLogger("etamp.bus")
PROBE_TIMEOUTS_MS = (3000, 6000)  # a client's tries to open before it calls a reachable router's refusal


class SecurityError(ValueError):
    """A TLS or authentication setting a person must fix; the message names the flag."""


class CredentialsRefused(SecurityError):
    """The router is reachable but will not admit this session (its credentials, or its TLS CA)."""


@dataclass(frozen=True)
class BusSecurity:
    """TLS and user/password authentication of a session's links; every part is optional.

    - ``tls_ca``: the CA certificate (PEM) that signed the router's certificate; a node that connects to a
      ``tls/`` endpoint checks the other side with it.
    - ``tls_cert`` / ``tls_key``: this node's certificate and key (PEM), presented on its ``tls/`` listeners
      (the router; the coordinator's embedded peer).
    - ``user`` / ``password``: the credentials this node presents when it connects.
    - ``users_file``: ``user:password`` lines; a listening node admits only these users.
    - ``config_file``: a Zenoh json5 configuration to start from (anything Zenoh supports, e.g. mTLS, ACLs).
    """

    tls_ca: Path | None = None
    tls_cert: Path | None = None
    tls_key: Path | None = None
    user: str | None = None
    password: str | None = field(default=None, repr=False)
    users_file: Path | None = None
    config_file: Path | None = None
    scratch: Path | None = field(default=None, repr=False)  # a directory this object made and removes

    def __post_init__(self) -> None:
        if (self.tls_cert is None) != (self.tls_key is None):
            raise SecurityError(
                "--tls-cert and --tls-key go together: give both (the certificate and its key)"
            )
        if (self.user is None) != (self.password is None):
            raise SecurityError(
                "--zenoh-user needs a password (--zenoh-password-file or ETAMP_ZENOH_PASSWORD) "
                "and a password needs --zenoh-user"
            )
        if self.user is not None and (not self.user or ":" in self.user or self.user.strip() != self.user):
            raise SecurityError(
                f"invalid --zenoh-user {self.user!r}: non-empty, no ':' and no surrounding spaces"
            )
        if self.password is not None and not self.password:
            raise SecurityError("the Zenoh password is empty: put the password in the file (one line)")
        for flag, path in (
            ("--tls-ca", self.tls_ca),
            ("--tls-cert", self.tls_cert),
            ("--tls-key", self.tls_key),
            ("--zenoh-users", self.users_file),
            ("--zenoh-config", self.config_file),
        ):
            if path is not None and not Path(path).is_file():
                raise SecurityError(f"{flag} {path}: no such file")

    @property
    def enabled(self) -> bool:
        return any(
            v is not None for v in (self.tls_ca, self.tls_cert, self.user, self.users_file, self.config_file)
        )

    @classmethod
    def ephemeral(cls) -> BusSecurity:
        """For the embedded default: a random password for the local workers, in a private users file."""
        scratch = Path(tempfile.mkdtemp(prefix="etamp-bus-"))
        password = secrets.token_urlsafe(24)
        users = scratch / "users.txt"
        fd = os.open(users, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(f"{LOCAL_WORKER_USER}:{password}\n")
        return cls(user=LOCAL_WORKER_USER, password=password, users_file=users, scratch=scratch)

    def for_workers(self) -> BusSecurity:
        """What a worker of this (listening) node needs: the same CA and credentials, no listener parts."""
        return replace(self, tls_cert=None, tls_key=None, users_file=None, scratch=None)

    def worker_args(self) -> list[str]:
        """``etamp worker`` flags for :meth:`for_workers` (the password goes in :meth:`worker_env`)."""
        args: list[str] = []
        if self.tls_ca is not None:
            args += ["--tls-ca", str(self.tls_ca)]
        if self.user is not None:
            args += ["--zenoh-user", self.user]
        if self.config_file is not None:
            args += ["--zenoh-config", str(self.config_file)]
        return args

    def worker_env(self) -> dict[str, str]:
        return {"ETAMP_ZENOH_PASSWORD": self.password} if self.password is not None else {}

    def cleanup(self) -> None:
        if self.scratch is not None:
            shutil.rmtree(self.scratch, ignore_errors=True)

    def apply(self, c: zenoh.Config) -> None:
        if self.tls_ca is not None:
            c.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(self.tls_ca)))
        if self.tls_cert is not None and self.tls_key is not None:
            c.insert_json5("transport/link/tls/listen_certificate", json.dumps(str(self.tls_cert)))
            c.insert_json5("transport/link/tls/listen_private_key", json.dumps(str(self.tls_key)))
        if self.user is not None and self.password is not None:
            c.insert_json5("transport/auth/usrpwd/user", json.dumps(self.user))
            c.insert_json5("transport/auth/usrpwd/password", json.dumps(self.password))
        if self.users_file is not None:
            c.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(self.users_file)))

    def check_endpoints(self, connect: Sequence[str], listen: Sequence[str]) -> None:
        """A ``tls/`` endpoint needs its certificate: say so before Zenoh fails with a vaguer message."""
        if self.config_file is not None:
            return  # the file may hold them
        if any(ep.startswith("tls/") for ep in listen) and self.tls_cert is None:
            raise SecurityError("listening on a tls/ endpoint needs --tls-cert FILE and --tls-key FILE")
        if any(ep.startswith("tls/") for ep in connect) and self.tls_ca is None:
            raise SecurityError(
                "connecting to a tls/ endpoint needs --tls-ca FILE (the CA that signed the "
                "router's certificate)"
            )


NO_SECURITY = BusSecurity()


@dataclass(frozen=True)
class BusConfig:
    """What a Zenoh session needs: its mode and its explicit endpoints."""

    mode: Mode = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    lease_ms: int | None = None  # transport/link/tx/lease; None: Zenoh's default (10 s)
    wait_for_connect: bool = True  # a client that starts before its router waits for it
    extra: dict[str, object] = field(default_factory=dict)  # more json5 settings, key path -> value
    security: BusSecurity = NO_SECURITY

    def to_zenoh(self, *, connect_timeout_ms: int | None = None) -> zenoh.Config:
        if os.environ.get("ZENOH_RUNTIME") == "":  # Zenoh panics opening a session with it empty
            raise ValueError(
                "ZENOH_RUNTIME is set but empty: unset it, or give Zenoh's runtime configuration, "
                "e.g. ZENOH_RUNTIME='(app: (worker_threads: 2))'"
            )
        for ep in (*self.connect, *self.listen):
            check_endpoint(ep)
        if self.mode == "client" and not self.connect:
            raise ValueError("a client session needs --connect ENDPOINT (e.g. tcp/127.0.0.1:7447)")
        self.security.check_endpoints(self.connect, self.listen)
        if self.security.config_file is not None:
            try:
                c = zenoh.Config.from_file(str(self.security.config_file))
            except Exception as exc:  # Zenoh's parse error names the line
                raise SecurityError(f"--zenoh-config {self.security.config_file}: {exc}") from None
        else:
            c = zenoh.Config()
        c.insert_json5("mode", json.dumps(self.mode))
        c.insert_json5("scouting/multicast/enabled", "false")
        c.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        c.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        if connect_timeout_ms is not None and self.connect:
            # one try of this long, failing (open_session decides whether to try again)
            timeouts = dict.fromkeys(("router", "peer", "client"), connect_timeout_ms)
            c.insert_json5("connect/timeout_ms", json.dumps(timeouts))
            c.insert_json5("connect/exit_on_failure", json.dumps(dict.fromkeys(timeouts, True)))
        elif self.wait_for_connect and self.connect:
            # -1: retry forever (a container may start before the router); per mode in Zenoh 1.x
            c.insert_json5("connect/timeout_ms", json.dumps({"router": -1, "peer": -1, "client": -1}))
        if self.lease_ms is not None:
            c.insert_json5("transport/link/tx/lease", str(int(self.lease_ms)))
        self.security.apply(c)
        for key, value in self.extra.items():
            c.insert_json5(key, json.dumps(value))
        return c

    def open(self) -> zenoh.Session:
        return zenoh.open(self.to_zenoh())


def open_session(config: BusConfig, on_wait: Callable[[str], None] | None = None) -> zenoh.Session:
    """Open a session. A client that waits for its router (``wait_for_connect``) waits as long as the router
    is unreachable, but raises :class:`CredentialsRefused` at once when the router answers and will not
    admit it: Zenoh itself would retry such a refusal forever without saying why."""
    if config.mode != "client" or not config.connect or not config.wait_for_connect:
        return config.open()
    refusals = 0
    waiting_told = False
    while True:
        started = time.monotonic()
        try:
            return zenoh.open(config.to_zenoh(connect_timeout_ms=PROBE_TIMEOUTS_MS[min(refusals, 1)]))
        except zenoh.ZError:
            pass
        verdict = refusal(config)
        if verdict is None:  # nobody there yet: keep waiting
            refusals = 0
            if not waiting_told and on_wait is not None:
                on_wait(f"{', '.join(config.connect)} is not reachable yet; waiting for it")
                waiting_told = True
            time.sleep(max(0.0, 0.5 - (time.monotonic() - started)))
            continue
        refusals += 1  # twice, the second time with longer to answer: a loaded router is not a refusal
        if refusals >= len(PROBE_TIMEOUTS_MS):
            raise CredentialsRefused(verdict)


def refusal(config: BusConfig, timeout_s: float = 3.0) -> str | None:
    """Why a reachable router would not open a session for ``config`` (None: no endpoint answers at all)."""
    sec = config.security
    for ep in config.connect:
        proto, _, rest = ep.partition("/")
        if proto not in ("tcp", "tls"):
            continue
        host, _, port = rest.rpartition(":")
        host = host.strip("[]")
        try:
            sock = socket.create_connection((host, int(port)), timeout=timeout_s)
        except OSError:
            continue
        with sock:
            if proto == "tls" and sec.tls_ca is not None:
                context = ssl.create_default_context(cafile=str(sec.tls_ca))
                try:
                    with context.wrap_socket(sock, server_hostname=host):
                        pass
                except ssl.SSLCertVerificationError as exc:
                    return (
                        f"the router at {ep} was refused: its TLS certificate is not one --tls-ca "
                        f"{sec.tls_ca} vouches for ({exc.verify_message}); use the CA that signed it, "
                        "and a name or address the certificate lists"
                    )
                except (ssl.SSLError, OSError):
                    continue
        if sec.user is None:
            return (
                f"the router at {ep} refused this session: it admits only the users of its --zenoh-users "
                "file; give --zenoh-user NAME and --zenoh-password-file FILE"
            )
        return (
            f"the router at {ep} refused the credentials of Zenoh user {sec.user!r}: wrong password, or a "
            "user its --zenoh-users file does not list (check --zenoh-user and --zenoh-password-file)"
        )
    return None


def check_endpoint(endpoint: str) -> str:
    """``tcp/host:port`` (or udp/quic/tls/unixsock-stream); raise ValueError with an example otherwise."""
    proto, sep, rest = endpoint.partition("/")
    ok = bool(sep) and proto in PROTOCOLS and bool(rest)
    if ok and proto != "unixsock-stream":
        host, colon, port = rest.rpartition(":")
        ok = bool(colon) and bool(host) and port.isdigit() and 0 <= int(port) < 65536
    if not ok:
        raise ValueError(
            f"invalid Zenoh endpoint {endpoint!r}: expected e.g. tcp/127.0.0.1:7447 or tcp/router:7447"
        )
    return endpoint


def router_config(
    listen: Sequence[str] = (DEFAULT_ROUTER_LISTEN,), security: BusSecurity | None = None
) -> BusConfig:
    return BusConfig(
        mode="router", listen=tuple(listen), wait_for_connect=False, security=security or NO_SECURITY
    )


def coordinator_config(
    connect: Sequence[str] = (), listen: Sequence[str] = (), security: BusSecurity | None = None
) -> BusConfig:
    """Client of a router when ``connect`` is given, else a loopback peer that local workers connect to."""
    sec = security or NO_SECURITY
    if connect:
        return BusConfig(mode="client", connect=tuple(connect), security=sec)
    return BusConfig(
        mode="peer",
        listen=tuple(listen) or (f"tcp/127.0.0.1:{free_port()}",),
        wait_for_connect=False,
        security=sec,
    )


def worker_config(
    connect: Sequence[str], mode: Mode = "client", security: BusSecurity | None = None
) -> BusConfig:
    """A worker dials out only (no listening socket) and uses a short lease so a hang is seen in ~2 s."""
    if not connect:
        raise ValueError(
            "a worker needs --connect ENDPOINT (a router or a coordinator), e.g. tcp/127.0.0.1:7447"
        )
    if mode == "router":
        raise ValueError("a worker runs as client or peer, not router (start `etamp router` for that)")
    return BusConfig(
        mode=mode, connect=tuple(connect), lease_ms=WORKER_LEASE_MS, security=security or NO_SECURITY
    )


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
