"""``etamp db``, and what ``etamp serve`` / ``etamp coordinator`` say about a store they cannot use: a
message naming the fix and a distinct exit code (2 usage, 3 unreachable, 4 schema version)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from services.bus.config import free_port
from services.jobs import migrations


def etamp(*args: str, env: dict[str, str] | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )


def test_migrate_creates_then_keeps_the_schema_and_status_reports(pg_empty_url):
    first = etamp("db", "migrate", "--db", pg_empty_url)
    assert first.returncode == 0 and f"schema version 0 -> {migrations.LATEST}" in first.stdout, first.stderr
    again = etamp("db", "migrate", "--db", pg_empty_url)
    assert again.returncode == 0 and "nothing to do" in again.stdout
    status = etamp("db", "status", "--db", pg_empty_url)
    assert status.returncode == 0 and "queued 0" in status.stdout and "coordinators live: 0" in status.stdout


def test_roles_refuse_a_database_without_the_schema(pg_empty_url, tmp_path):
    for args in (
        ["coordinator", "--db", pg_empty_url],
        ["serve", "--db", pg_empty_url, "--coordinators", "0", "--port", "0", "--data-dir", str(tmp_path)],
    ):
        proc = etamp(*args)
        assert proc.returncode == 4, (args, proc.stderr)
        assert "no etamp tables" in proc.stderr and f"etamp db migrate --db {pg_empty_url}" in proc.stderr
    assert etamp("db", "status", "--db", pg_empty_url).returncode == 4


def test_an_unreachable_database_is_exit_3_with_the_address(tmp_path):
    url = f"postgresql://etamp@127.0.0.1:{free_port()}/etamp"
    for args in (
        ["coordinator", "--db", url],
        ["db", "migrate", "--db", url],
        ["serve", "--db", url, "--port", "0", "--data-dir", str(tmp_path)],
    ):
        proc = etamp(*args)
        assert proc.returncode == 3, (args, proc.stderr)
        assert "cannot connect to the job database" in proc.stderr and url in proc.stderr
        assert "Traceback" not in proc.stderr


def test_usage_errors_are_exit_2(tmp_path, pg_url):
    cases = {
        ("coordinator",): "give the shared job store",
        ("coordinator", "--db", f"sqlite:{tmp_path}/x.sqlite3"): "belongs to the one `etamp serve`",
        ("coordinator", "--db", "mysql://h/db"): "unknown database URL",
        ("coordinator", "--db", "postgresql://h"): "names no database",
        ("serve", "--coordinators", "0", "--data-dir", str(tmp_path)): "leaves nobody to run the jobs",
        ("serve", "--db", pg_url, "--coordinators", "0", "--workers", "2"): "--workers is for a coordinator",
        (
            "serve",
            "--db",
            pg_url,
            "--coordinators",
            "0",
            "--connect",
            "tcp/r:7447",
        ): "--connect is for a coordinator",
        ("db", "migrate"): "give the store",
        (
            "serve",
            "--db",
            pg_url,
            "--on-restart",
            "interrupt",
            "--port",
            "0",
        ): "--on-restart is for the SQLite",
        ("db", "migrate", "--db", pg_url, "--db-password-file", str(tmp_path / "missing")): "cannot read",
    }
    for args, message in cases.items():
        proc = etamp(*args)
        assert proc.returncode == 2, (args, proc.stdout, proc.stderr)
        assert message in proc.stderr, (args, proc.stderr)
    (tmp_path / "empty").write_text("\n")
    proc = etamp("db", "migrate", "--db", pg_url, "--db-password-file", str(tmp_path / "empty"))
    assert proc.returncode == 2 and "is empty" in proc.stderr


@pytest.fixture
def password_role(pg_cluster):
    """A role that must give its password (scram), ahead of the cluster's trust rule."""
    import psycopg

    hba = pg_cluster.data / "pg_hba.conf"
    rule = "host all etamp_pw 127.0.0.1/32 scram-sha-256\n"
    with psycopg.connect(pg_cluster.admin_url, autocommit=True) as conn:
        conn.execute("DROP ROLE IF EXISTS etamp_pw")
        conn.execute("CREATE ROLE etamp_pw LOGIN CREATEDB PASSWORD 's3cret-db-pass'")
        text = hba.read_text()
        if rule not in text:
            hba.write_text(rule + text)
        conn.execute("SELECT pg_reload_conf()")
    url = pg_cluster.create_database()
    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute("GRANT ALL ON SCHEMA public TO etamp_pw")
    yield url.replace("postgres@", "etamp_pw@")
    pg_cluster.drop_database(url)


def test_the_password_comes_from_a_file_and_never_shows(password_role, tmp_path):
    wrong, right = tmp_path / "wrong", tmp_path / "right"
    wrong.write_text("nope\n")
    right.write_text("s3cret-db-pass\n")
    denied = etamp("db", "migrate", "--db", password_role, "--db-password-file", str(wrong))
    assert denied.returncode == 3 and "password authentication failed" in denied.stderr
    assert "nope" not in denied.stderr
    ok = etamp("db", "migrate", "--db", password_role, env={"ETAMP_DB_PASSWORD_FILE": str(right)})
    assert ok.returncode == 0, ok.stderr
    in_url = password_role.replace("etamp_pw@", "etamp_pw:wrong-in-url@")
    shown = etamp("db", "status", "--db", in_url)
    assert shown.returncode == 3 and "wrong-in-url" not in shown.stderr and "etamp_pw:***@" in shown.stderr
