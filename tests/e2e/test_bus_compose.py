"""compose.yaml and docker/Dockerfile, checked without a Docker engine: structure, and the commands they
run parse with etamp's own argument parsers; `docker-compose config` validates the file where installed."""

from __future__ import annotations

import argparse
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from api import cli as serve_cli
from services.bus import router_cli
from services.jobs import coordinator_cli, db_cli
from worker import cli as worker_cli

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((REPO / "compose.yaml").read_text())


def parse(module, argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(exit_on_error=False)
    module.add_arguments(p)
    return p.parse_args(argv)


def test_services_and_shape(compose: dict) -> None:
    assert "name" not in compose, "Debian's docker-compose 1.29 rejects a top-level name:"
    services = compose["services"]
    assert set(services) == {"certs", "postgres", "migrate", "router", "api", "coordinator", "worker"}
    for name, svc in services.items():
        hc = svc["healthcheck"]
        assert hc["test"][0] == "CMD" and len(hc["test"]) > 1, name
        if name == "postgres":
            continue
        assert svc["image"] == "etamp:latest", name
        assert svc["build"]["dockerfile"] == "docker/Dockerfile"
        assert (REPO / svc["build"]["context"] / svc["build"]["dockerfile"]).is_file()
    for name in ("coordinator", "worker"):
        assert services[name]["depends_on"]["router"]["condition"] == "service_healthy"
    for name in ("api", "coordinator"):
        assert services[name]["depends_on"]["migrate"]["condition"] == "service_completed_successfully"


def test_postgres_is_the_shared_store(compose: dict) -> None:
    """PostgreSQL with a volume and a health check; the schema is migrated before anyone uses it; the API
    and the coordinators reach it with the same URL and the password from the certs volume."""
    services = compose["services"]
    pg = services["postgres"]
    assert pg["image"].startswith("postgres:15")
    assert any(v.startswith("pgdata:/var/lib/postgresql/data") for v in pg["volumes"])
    assert pg["healthcheck"]["test"][1] == "pg_isready"
    assert pg["environment"]["POSTGRES_PASSWORD_FILE"] == "/certs/db.password"
    migrate = services["migrate"]
    assert migrate["command"] == ["db", "migrate"] and parse_db(migrate["command"]).action == "migrate"
    assert migrate["depends_on"]["postgres"]["condition"] == "service_healthy"
    urls = set()
    for name in ("migrate", "api", "coordinator"):
        env = services[name]["environment"]
        urls.add(env["ETAMP_DB"])
        assert env["ETAMP_DB_PASSWORD_FILE"] == "/certs/db.password", name
        assert "certs:/certs:ro" in services[name]["volumes"], name
    assert urls == {
        f"postgresql://{pg['environment']['POSTGRES_USER']}@postgres:5432/{pg['environment']['POSTGRES_DB']}"
    }
    assert "pgdata" in compose["volumes"]


def parse_db(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(exit_on_error=False)
    db_cli.add_arguments(p)
    return p.parse_args(argv[1:])


def test_coordinators_scale_and_share_recordings_with_the_api(compose: dict) -> None:
    services = compose["services"]
    coordinator = services["coordinator"]
    assert "container_name" not in coordinator and "ports" not in coordinator, "--scale coordinator=N"
    assert coordinator["command"][0] == "coordinator"
    args = parse(coordinator_cli, coordinator["command"][1:])
    assert args.connect == "tls/router:7447" and coordinator["stop_signal"] == "SIGTERM"
    api = services["api"]
    serve = parse(serve_cli, api["command"][1:])
    assert api["command"][0] == "serve" and serve.coordinators == 0 and serve.connect is None
    for name in ("api", "coordinator"):
        assert services[name]["environment"]["ETAMP_RECORDINGS_DIR"] == "/var/lib/etamp/recordings"
        assert "recordings:/var/lib/etamp/recordings" in services[name]["volumes"], name


def test_worker_scales(compose: dict) -> None:
    worker = compose["services"]["worker"]
    assert "container_name" not in worker and "ports" not in worker, "--scale worker=N needs neither"
    args = parse(worker_cli, worker["command"][1:])
    assert worker["command"][0] == "worker" and args.connect == ["tls/router:7447"] and args.mode == "client"
    hc = parse(worker_cli, worker["healthcheck"]["test"][3:])
    assert worker["healthcheck"]["test"][1:3] == ["etamp", "worker"] and hc.health_check
    assert worker["stop_signal"] == "SIGTERM"


def test_router_and_api(compose: dict) -> None:
    router = compose["services"]["router"]
    assert router["command"][0] == "router"
    args = parse(router_cli, router["command"][1:])
    assert args.listen == ["tls/0.0.0.0:7447"]
    assert "7447:7447" in router["ports"]
    api = compose["services"]["api"]
    assert api["command"][:3] == ["serve", "--coordinators", "0"]
    assert "--host" in api["command"] and "0.0.0.0" in api["command"]
    mounts = {v.split(":")[1] for v in api["volumes"]}
    assert {"/var/lib/etamp/recordings", "/certs"} <= mounts
    used = {v.split(":")[0] for svc in compose["services"].values() for v in svc.get("volumes", [])}
    assert set(compose["volumes"]) == used


def test_secure_by_default(compose: dict) -> None:
    """TLS and a users file on the router, credentials for the API and the workers, the API's token: all
    from the `certs` service's files, which exist before anyone starts."""
    services = compose["services"]
    certs = services["certs"]
    assert certs["command"][:3] == ["certs", "--out", "/certs"]
    router = parse(router_cli, services["router"]["command"][1:])
    assert (router.tls_cert, router.tls_key, router.zenoh_users) == (
        Path("/certs/router.pem"),
        Path("/certs/router.key"),
        Path("/certs/users.txt"),
    )
    assert services["router"]["depends_on"]["certs"]["condition"] == "service_completed_successfully"
    for name, user in (("coordinator", "coordinator"), ("worker", "worker")):
        env = services[name]["environment"]
        assert env["ETAMP_TLS_CA"] == "/certs/ca.pem" and env["ETAMP_ZENOH_USER"] == user, name
        assert env["ETAMP_ZENOH_PASSWORD_FILE"] == f"/certs/{user}.password", name
        assert "certs:/certs:ro" in services[name]["volumes"], name
    assert services["api"]["environment"]["ETAMP_TOKEN_FILE"] == "/certs/api.token"
    from services.bus import certs_cli

    assert "--user" not in certs["command"] and "coordinator" in certs_cli.DEFAULT_USERS, (
        "the certs service makes the coordinators' Zenoh password"
    )


def test_dockerfile() -> None:
    text = (REPO / "docker" / "Dockerfile").read_text()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert lines[0] == "FROM python:3.11-slim"
    users = [ln.split()[1] for ln in lines if ln.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    assert any(ln.startswith("HEALTHCHECK") for ln in lines)
    assert 'ENTRYPOINT ["etamp"]' in lines
    assert any("pip install" in ln for ln in lines)


@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="docker-compose is not installed")
def test_docker_compose_validates() -> None:
    out = subprocess.run(
        ["docker-compose", "-f", "compose.yaml", "config", "--services"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert sorted(out.stdout.split()) == [
        "api",
        "certs",
        "coordinator",
        "migrate",
        "postgres",
        "router",
        "worker",
    ]
