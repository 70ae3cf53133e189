"""``etamp certs --out DIR --host router``: the TLS certificates and credentials of a deployment.

Writes into DIR (files holding secrets are mode 0600):

- ``ca.pem`` / ``ca.key``: a private certificate authority (copy ``ca.pem`` to every host that connects);
- ``router.pem`` / ``router.key``: the router's certificate, valid for every ``--host`` name and address;
- ``users.txt``: the router's ``user:password`` dictionary (``--zenoh-users``), one random password per
  ``--user``, and ``<user>.password`` for each (``--zenoh-password-file``);
- ``api.token``: a bearer token for the HTTP API (``etamp serve --token-file``,
  ``etamp submit --token-file``);
- ``db.password``: a password for the job database's user (PostgreSQL's ``POSTGRES_PASSWORD_FILE``, etamp's
  ``--db-password-file``).

Existing files are kept (``--force`` replaces them), so ``etamp certs`` can run at every container start.
"""

from __future__ import annotations

import argparse
import datetime
import ipaddress
import os
import secrets
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.hazmat.primitives.asymmetric.types import (
        CertificateIssuerPrivateKeyTypes,
        PrivateKeyTypes,
    )

DEFAULT_USERS = ("api", "coordinator", "worker")
VALID_DAYS = 825


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", type=Path, required=True, help="directory for the files (created if missing)"
    )
    parser.add_argument(
        "--host",
        action="append",
        metavar="NAME",
        help="DNS names or IP addresses the router is reached at (repeatable or comma-separated; "
        "default: localhost, 127.0.0.1 and this machine's name)",
    )
    parser.add_argument(
        "--user",
        action="append",
        metavar="NAME",
        help=f"Zenoh user to create (repeatable; default {', '.join(DEFAULT_USERS)})",
    )
    parser.add_argument("--force", action="store_true", help="replace existing files")


def run(args: argparse.Namespace) -> int:
    from services.errors import CliError

    # --host a,b,c is the same as --host a --host b --host c (one compose argument for several names)
    hosts = [h.strip() for arg in args.host for h in arg.split(",") if h.strip()] if args.host else []
    hosts = hosts or ["localhost", "127.0.0.1", _hostname()]
    users = args.user or list(DEFAULT_USERS)
    for user in users:
        if not user or ":" in user or user != user.strip() or "/" in user:
            raise CliError(
                f"invalid --user {user!r}: a non-empty name without ':', '/' or surrounding spaces"
            )
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        written = make_all(args.out, hosts, users, force=args.force)
    except OSError as exc:
        raise CliError(f"cannot write to --out {args.out}: {exc.strerror or exc}") from None
    except ValueError as exc:  # a ca.pem / ca.key there that cryptography cannot read or sign with
        raise CliError(f"cannot use the CA in --out {args.out}: {exc} (--force makes a new one)") from None
    kept = "" if written else " (all files already there; --force replaces them)"
    print(f"etamp certs: {args.out}: {', '.join(written) or 'nothing new'}{kept}", file=sys.stderr)
    return 0


def make_all(out: Path, hosts: list[str], users: list[str], *, force: bool = False) -> list[str]:
    """Create what is missing (everything with ``force``); return the names of the files written."""
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    written: list[str] = []
    if force or not (out / "ca.pem").exists() or not (out / "ca.key").exists():
        ca_key, ca_cert = _ca()
        _write(out / "ca.key", _key_pem(ca_key), secret=True)
        _write(out / "ca.pem", ca_cert.public_bytes(serialization.Encoding.PEM))
        written += ["ca.pem", "ca.key"]
        force = True  # a new CA: the router's certificate must be signed again
    if force or not (out / "router.pem").exists() or not (out / "router.key").exists():
        ca_cert = x509.load_pem_x509_certificate((out / "ca.pem").read_bytes())
        issuer_key = _issuer_key(
            serialization.load_pem_private_key((out / "ca.key").read_bytes(), password=None), out / "ca.key"
        )
        key, cert = _leaf(issuer_key, ca_cert, hosts)
        _write(out / "router.key", _key_pem(key), secret=True)
        _write(out / "router.pem", cert.public_bytes(serialization.Encoding.PEM))
        written += ["router.pem", "router.key"]
    lines = []
    for user in users:
        pw_file = out / f"{user}.password"
        if force or not pw_file.exists():
            _write(pw_file, (secrets.token_urlsafe(24) + "\n").encode(), secret=True)
            written.append(pw_file.name)
        lines.append(f"{user}:{pw_file.read_text().strip()}")
    users_file = out / "users.txt"
    content = ("\n".join(lines) + "\n").encode()
    if not users_file.exists() or users_file.read_bytes() != content:
        _write(users_file, content, secret=True)
        written.append(users_file.name)
    if force or not (out / "api.token").exists():
        _write(out / "api.token", (secrets.token_urlsafe(32) + "\n").encode(), secret=True)
        written.append("api.token")
    if force or not (out / "db.password").exists():
        _write(out / "db.password", (secrets.token_urlsafe(24) + "\n").encode(), secret=True)
        written.append("db.password")
    return written


def _hostname() -> str:
    import socket

    return socket.gethostname()


def _issuer_key(key: PrivateKeyTypes, path: Path) -> CertificateIssuerPrivateKeyTypes:
    """The CA key as a key that signs certificates; a key of another kind is refused, saying so (DSA too:
    cryptography deprecates it)."""
    from cryptography.hazmat.primitives.asymmetric import ec, ed448, ed25519, rsa

    if not isinstance(
        key, (ec.EllipticCurvePrivateKey, rsa.RSAPrivateKey, ed25519.Ed25519PrivateKey, ed448.Ed448PrivateKey)
    ):
        raise ValueError(f"{path} holds a {type(key).__name__}; a CA key is EC, RSA, Ed25519 or Ed448")
    return key


def _ca() -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "etamp deployment CA")])
    now = datetime.datetime.now(datetime.UTC)
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_cert_sign=True,
                crl_sign=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def _leaf(
    ca_key: CertificateIssuerPrivateKeyTypes, ca_cert: x509.Certificate, hosts: list[str]
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    names: list[x509.GeneralName] = []
    for host in dict.fromkeys(hosts):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, hosts[0])]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.SubjectAlternativeName(names), critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
            critical=False,
        )
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def _write(path: Path, data: bytes, *, secret: bool = False) -> None:
    """Write through a temporary file and rename, so a reader never sees half a key."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if secret else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.replace(tmp, path)
