"""The TLS and authentication flags shared by ``etamp router``, ``etamp worker`` and ``etamp serve``.

Each flag falls back to an ``ETAMP_*`` variable (so compose files and systemd units need no long command
lines). A password is never a flag (command lines are visible to every local user in ``ps``): it comes from
``--zenoh-password-file`` or ``ETAMP_ZENOH_PASSWORD``.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Mapping
from pathlib import Path

from services.bus.config import BusSecurity, SecurityError

# flag dest -> (flag, environment variable, help)
FLAGS: dict[str, tuple[str, str, str]] = {
    "zenoh_config": (
        "--zenoh-config",
        "ETAMP_ZENOH_CONFIG",
        "a Zenoh json5 config to start from (mTLS, ACLs...); the other flags are written over it",
    ),
    "tls_ca": ("--tls-ca", "ETAMP_TLS_CA", "CA certificate (PEM) to check the router's TLS certificate with"),
    "tls_cert": ("--tls-cert", "ETAMP_TLS_CERT", "this node's TLS certificate (PEM) for its tls/ listeners"),
    "tls_key": ("--tls-key", "ETAMP_TLS_KEY", "the private key (PEM) of --tls-cert"),
    "zenoh_user": ("--zenoh-user", "ETAMP_ZENOH_USER", "user name to present to the router"),
    "zenoh_password_file": (
        "--zenoh-password-file",
        "ETAMP_ZENOH_PASSWORD_FILE",
        "file holding the password of --zenoh-user (or set ETAMP_ZENOH_PASSWORD)",
    ),
    "zenoh_users": (
        "--zenoh-users",
        "ETAMP_ZENOH_USERS",
        "user:password lines; a listening node admits only these users",
    ),
}
PATH_FLAGS = ("zenoh_config", "tls_ca", "tls_cert", "tls_key", "zenoh_password_file", "zenoh_users")


def add_security_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("Zenoh security (TLS endpoints are tls/HOST:PORT)")
    for dest, (flag, env, text) in FLAGS.items():
        kind = Path if dest in PATH_FLAGS else str
        group.add_argument(
            flag, dest=dest, type=kind, metavar="FILE" if kind is Path else "NAME", help=f"{text} (env {env})"
        )


def security_from_values(
    values: Mapping[str, object], environ: Mapping[str, str] | None = None
) -> BusSecurity:
    """A BusSecurity from flag values (None: not given), falling back to the environment."""
    environ = os.environ if environ is None else environ

    def get(dest: str) -> object:
        value = values.get(dest)
        if value is None:
            raw = environ.get(FLAGS[dest][1], "")
            value = (Path(raw) if dest in PATH_FLAGS else raw) if raw != "" else None
        return value

    def path(dest: str) -> Path | None:
        value = get(dest)
        return None if value is None else Path(str(value))

    def text(dest: str) -> str | None:
        value = get(dest)
        return None if value is None else str(value)

    password_file = get("zenoh_password_file")
    password = environ.get("ETAMP_ZENOH_PASSWORD") or None
    if password_file is not None:
        if password is not None and values.get("zenoh_password_file") is None:
            raise SecurityError("both ETAMP_ZENOH_PASSWORD and ETAMP_ZENOH_PASSWORD_FILE are set: keep one")
        try:
            password = Path(str(password_file)).read_text().strip()
        except OSError as exc:
            raise SecurityError(
                f"cannot read --zenoh-password-file {password_file}: {exc.strerror or exc}"
            ) from None
        if not password:
            raise SecurityError(f"--zenoh-password-file {password_file} is empty: put the password in it")
    return BusSecurity(
        tls_ca=path("tls_ca"),
        tls_cert=path("tls_cert"),
        tls_key=path("tls_key"),
        user=text("zenoh_user"),
        password=password,
        users_file=path("zenoh_users"),
        config_file=path("zenoh_config"),
    )


def security_from_args(args: argparse.Namespace, environ: Mapping[str, str] | None = None) -> BusSecurity:
    return security_from_values({dest: getattr(args, dest, None) for dest in FLAGS}, environ)
