"""A private PostgreSQL cluster for tests and benchmarks: ``initdb`` + ``postgres`` in a temporary directory
on a free loopback port, with its socket in that directory; nothing else on the machine is touched.

PostgreSQL refuses to run as root, so under root the server runs as the ``postgres`` user (Debian's package
creates it). The server is this process's child and gets SIGINT (a fast shutdown) if this process dies, so
a killed test run leaves no server behind. Binaries: ``ETAMP_PG_BINDIR``, else the newest
``/usr/lib/postgresql/*/bin`` (Debian's ``postgresql`` package), else ``pg_config --bindir``.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import pwd
import shutil
import signal
import subprocess
import tempfile
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

PR_SET_PDEATHSIG = 1


class ClusterError(RuntimeError):
    pass


def bindir() -> Path:
    env = os.environ.get("ETAMP_PG_BINDIR")
    if env:
        return Path(env)
    debian = sorted(
        Path("/usr/lib/postgresql").glob("*/bin/initdb"),
        key=lambda p: int(p.parent.parent.name) if p.parent.parent.name.isdigit() else 0,
    )
    if debian:
        return debian[-1].parent
    pg_config = shutil.which("pg_config")
    if pg_config:
        out = subprocess.run(
            [pg_config, "--bindir"], capture_output=True, text=True, check=False
        ).stdout.strip()
        if out and (Path(out) / "initdb").exists():
            return Path(out)
    raise ClusterError("PostgreSQL is not installed: apt-get install postgresql (or set ETAMP_PG_BINDIR)")


class PgCluster:
    def __init__(self, *, durable: bool = True, port: int | None = None) -> None:
        """``durable=False`` turns fsync off (tests: faster, nothing to keep); benchmarks keep it on."""
        self.bin = bindir()
        self.durable = durable
        if not port:
            from services.bus.config import free_port  # not at the top: the bus's module loads zenoh (0.2 s)

            port = free_port()
        self.port = port
        self.dir = Path(tempfile.mkdtemp(prefix="etamp-pg-"))
        self.data = self.dir / "data"
        self.proc: subprocess.Popen[bytes] | None = None
        self._user = None
        if os.geteuid() == 0:
            try:
                self._user = pwd.getpwnam("postgres")
            except KeyError:
                raise ClusterError(
                    "running as root needs the 'postgres' user (apt-get install postgresql)"
                ) from None
            os.chown(self.dir, self._user.pw_uid, self._user.pw_gid)
        os.chmod(self.dir, 0o700)

    @property
    def admin_url(self) -> str:
        return self.url("postgres")

    def url(self, dbname: str) -> str:
        return f"postgresql://postgres@127.0.0.1:{self.port}/{dbname}"

    def _demote(self) -> None:  # runs in the child, before exec
        if self._user is not None:
            os.setgid(self._user.pw_gid)
            os.setgroups([])
            os.setuid(self._user.pw_uid)
        # after setuid (a credential change clears it): the server stops when this process dies
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGINT)
        os.setsid()  # a Ctrl-C in the terminal goes to the test runner, which stops the server in order

    def start(self) -> PgCluster:
        init = subprocess.run(
            [
                str(self.bin / "initdb"),
                "-D",
                str(self.data),
                "-A",
                "trust",
                "-U",
                "postgres",
                "-E",
                "UTF8",
                "--no-instructions",
            ],
            capture_output=True,
            text=True,
            preexec_fn=self._demote,
            check=False,
        )
        if init.returncode != 0:
            raise ClusterError(f"initdb failed: {init.stderr.strip() or init.stdout.strip()}")
        self._launch()
        return self

    def _launch(self) -> None:
        options = [
            "-p",
            str(self.port),
            "-k",
            str(self.dir),
            "-c",
            "listen_addresses=127.0.0.1",
            "-c",
            "max_connections=200",
            "-c",
            "shared_buffers=64MB",
        ]
        if not self.durable:
            options += ["-c", "fsync=off", "-c", "synchronous_commit=off", "-c", "full_page_writes=off"]
        log = open(self.dir / "server.log", "ab")  # noqa: SIM115 (the child writes to it)
        self.proc = subprocess.Popen(
            [str(self.bin / "postgres"), "-D", str(self.data), *options],
            stdout=log,
            stderr=subprocess.STDOUT,
            preexec_fn=self._demote,
        )
        log.close()
        deadline = time.monotonic() + 30
        while True:
            if self.proc.poll() is not None:
                raise ClusterError(f"postgres exited: {(self.dir / 'server.log').read_text()[-2000:]}")
            ready = subprocess.run(
                [str(self.bin / "pg_isready"), "-h", "127.0.0.1", "-p", str(self.port), "-q"], check=False
            )
            if ready.returncode == 0:
                return
            if time.monotonic() > deadline:
                self.stop()
                raise ClusterError("postgres did not accept connections within 30 s")
            time.sleep(0.1)

    def create_database(self, name: str | None = None) -> str:
        """A new empty database; returns its URL."""
        import psycopg

        name = name or f"t_{uuid.uuid4().hex[:12]}"
        with psycopg.connect(self.admin_url, autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)

    def drop_database(self, url: str) -> None:
        import psycopg

        name = url.rsplit("/", 1)[1]
        with psycopg.connect(self.admin_url, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    def kill(self) -> None:
        """Stop the server at once (SIGKILL); its data stays for :meth:`restart`."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        # the postmaster's children notice its death and exit on their own
        time.sleep(0.5)

    def restart(self) -> None:
        """Stop (fast) and start again on the same data and port."""
        self.stop(remove=False)
        self._launch()

    def stop(self, *, remove: bool = True) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)  # fast shutdown: ends the sessions, writes a checkpoint
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.proc = None
        if remove:
            shutil.rmtree(self.dir, ignore_errors=True)


@contextlib.contextmanager
def running_cluster(*, durable: bool = True) -> Iterator[PgCluster]:
    cluster = PgCluster(durable=durable).start()
    try:
        yield cluster
    finally:
        cluster.stop()
