"""A deployment behind an authenticated router (TLS + Zenoh user/password, certificates made by
``etamp certs``): its workers serve, a rogue worker or session is refused, and a worker whose router is gone
past its grace exits."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import zenoh

from services.bus import codec, keys
from services.bus.certs_cli import make_all
from services.bus.config import DEFAULT_ROUTER_LISTEN, BusConfig, BusSecurity, free_port
from services.bus.pool import WorkerPool, connected_pool
from services.coordinator.pipeline import run_pipeline
from services.coordinator.spec import JobSpec
from services.planner.evaluation import EvalRequest
from tests.e2e.bus_support import SLEEP_SCENE, processes, spawn, wait_until, worker_args
from worker.cli import CREDENTIALS_REFUSED, ROUTER_LOST

pytestmark = pytest.mark.timeout(120)
DEP = "t-secure"


@pytest.fixture
def certs(tmp_path: Path) -> Path:
    out = tmp_path / "certs"
    out.mkdir()
    make_all(out, ["localhost", "127.0.0.1"], ["api", "worker"])
    (out / "wrong.password").write_text("not-the-password\n")
    return out


def _router_args(certs: Path, endpoint: str) -> list[str]:
    return [
        "router",
        "--listen",
        endpoint,
        "--tls-cert",
        str(certs / "router.pem"),
        "--tls-key",
        str(certs / "router.key"),
        "--zenoh-users",
        str(certs / "users.txt"),
    ]


def _worker(certs: Path, endpoint: str, wid: str, password: str | None, *extra: str) -> list[str]:
    args = [*worker_args(endpoint, DEP, wid, mode="client"), "--tls-ca", str(certs / "ca.pem"), *extra]
    if password is not None:
        args += ["--zenoh-user", "worker", "--zenoh-password-file", str(certs / password)]
    return args


def _api(certs: Path) -> BusSecurity:
    return BusSecurity(
        tls_ca=certs / "ca.pem", user="api", password=(certs / "api.password").read_text().strip()
    )


def _served_by(pool: WorkerPool, job_id: str, n: int) -> set[str]:
    """The workers that served ``n`` sleep evaluations of a new job (each ok)."""
    job = pool.bind_job(job_id, SLEEP_SCENE)
    results = [
        f.result(timeout=20) for f in [job.submit(EvalRequest("sleep", (1,), None, seed=i)) for i in range(n)]
    ]
    assert all(r.ok for r in results)
    return {str(r.worker) for r in results}


def test_only_workers_with_the_credentials_join(certs: Path) -> None:
    port = free_port()
    endpoint = f"tls/localhost:{port}"
    with processes() as procs:
        procs.append(spawn(_router_args(certs, f"tls/127.0.0.1:{port}")))
        procs.append(spawn(_worker(certs, endpoint, "good", "worker.password")))
        procs.append(spawn(_worker(certs, endpoint, "rogue-nopass", None)))
        procs.append(spawn(_worker(certs, endpoint, "rogue-wrongpass", "wrong.password")))
        with connected_pool([endpoint], DEP, wait_for=1, wait_s=40, security=_api(certs)) as pool:
            assert _served_by(pool, "job-s", 20) == {"good"}
            # the rogues are refused, say so and stop (waiting would not make their password right)
            assert [procs[i].wait(timeout=90) for i in (2, 3)] == [CREDENTIALS_REFUSED] * 2
            assert {w["id"] for w in pool.workers()} == {"good"}

            # a session without credentials cannot open, so it can neither list workers nor read scenes
            stranger = BusConfig(
                mode="client",
                connect=(endpoint,),
                wait_for_connect=False,
                security=BusSecurity(tls_ca=certs / "ca.pem"),
            )
            with pytest.raises(zenoh.ZError):
                stranger.open()
            # plain TCP to the TLS port is not a way in either
            with pytest.raises(zenoh.ZError):
                BusConfig(
                    mode="client",
                    connect=(f"tcp/127.0.0.1:{port}",),
                    wait_for_connect=False,
                    security=BusSecurity(
                        user="worker", password=(certs / "worker.password").read_text().strip()
                    ),
                ).open()
            # the legitimate side sees what it should (the same query from the stranger never ran)
            seen = pool.session.liveliness().get(keys.workers_alive_pattern(DEP), timeout=5)
            assert [keys.worker_id_of(str(r.ok.key_expr)) for r in seen if r.ok is not None] == ["good"]


def test_a_job_plans_through_the_authenticated_router(certs: Path) -> None:
    port = free_port()
    endpoint = f"tls/localhost:{port}"
    with processes() as procs:
        procs.append(spawn(_router_args(certs, f"tls/127.0.0.1:{port}")))
        procs.append(spawn(_worker(certs, endpoint, "w1", "worker.password")))
        with connected_pool([endpoint], DEP, wait_for=1, wait_s=40, security=_api(certs)) as pool:
            spec = JobSpec(task={"family": "transport", "bodies": 1, "seed": 0}, k=10, budget_s=60)
            outcome = run_pipeline(spec, lambda scene: pool.bind_job("job-tls", scene))
    assert outcome.status == "succeeded", outcome.reason
    assert outcome.stats["workers"]["per_worker_completed"] == {"w1": outcome.stats["workers"]["completed"]}


def test_a_worker_exits_when_its_router_is_gone_past_the_grace(certs: Path) -> None:
    port = free_port()
    endpoint = f"tls/localhost:{port}"
    with processes() as procs:
        router = spawn(_router_args(certs, f"tls/127.0.0.1:{port}"))
        procs.append(router)
        worker = spawn(_worker(certs, endpoint, "w-grace", "worker.password", "--router-grace", "1"))
        procs.append(worker)
        with connected_pool([endpoint], DEP, wait_for=1, wait_s=40, security=_api(certs)):
            pass
        router.kill()
        router.wait(5)
        assert worker.wait(timeout=30) == ROUTER_LOST  # a supervisor (compose, systemd) restarts it


def test_bad_security_flags_are_refused_with_a_message(certs: Path) -> None:
    cases = [
        (["worker", "--connect", "tls/localhost:1"], "needs --tls-ca"),
        (["worker", "--connect", "tcp/localhost:1", "--zenoh-user", "worker"], "needs a password"),
        (["worker", "--connect", "tcp/localhost:1", "--tls-ca", str(certs / "nope.pem")], "no such file"),
        (["router", "--listen", "tls/127.0.0.1:1"], "needs --tls-cert"),
        (["router", "--listen", "tcp/127.0.0.1:1", "--tls-cert", str(certs / "router.pem")], "go together"),
    ]
    for args, words in cases:
        result = subprocess.run(spawn_cmd(args), capture_output=True, text=True, timeout=60)
        assert result.returncode == 2, (args, result.stderr)
        assert words in result.stderr and "Traceback" not in result.stderr, (args, result.stderr)


def spawn_cmd(args: list[str]) -> list[str]:
    from services.coordinator.local_workers import ETAMP

    return [*ETAMP, *args]


def test_the_router_listens_on_loopback_unless_told_and_refuses_to_open_up_unprotected(
    tmp_path: Path, certs: Path
) -> None:
    assert DEFAULT_ROUTER_LISTEN.startswith("tcp/127.0.0.1:")
    open_tcp = f"tcp/0.0.0.0:{free_port()}"
    for args in (
        ["router", "--listen", open_tcp],  # neither TLS nor users
        ["router", "--listen", open_tcp, "--zenoh-users", str(certs / "users.txt")],  # users, no TLS
    ):
        result = subprocess.run(spawn_cmd(args), capture_output=True, text=True, timeout=60)
        assert result.returncode == 2, (args, result.stderr)
        assert "--insecure" in result.stderr and "Traceback" not in result.stderr, result.stderr
    log = tmp_path / "router.log"
    with processes() as procs:
        procs.append(spawn(["router", "--listen", open_tcp, "--insecure"], log=log))
        wait_until(lambda: "listening on" in log.read_text(), 30, "the router to listen")
        assert "reachable from other machines and admits anyone" in log.read_text()


def test_a_worker_whose_credentials_are_refused_says_so_and_exits_at_once(
    certs: Path, tmp_path: Path
) -> None:
    assert CREDENTIALS_REFUSED not in (0, 1, 2, ROUTER_LOST)
    port = free_port()
    endpoint = f"tls/localhost:{port}"
    with processes() as procs:
        procs.append(spawn(_router_args(certs, f"tls/127.0.0.1:{port}")))
        for name, password in (("wrongpass", "wrong.password"), ("nopass", None)):
            log = tmp_path / f"{name}.log"
            worker = spawn(_worker(certs, endpoint, name, password, "--router-grace", "600"), log=log)
            procs.append(worker)
            assert worker.wait(timeout=90) == CREDENTIALS_REFUSED, log.read_text()
            text = log.read_text()
            assert "refused" in text and "connected to" not in text, text
            assert "Traceback" not in text, text


def test_zenoh_users_are_bound_to_their_roles(certs: Path, tmp_path: Path) -> None:
    """The api user's password opens a session, but not as a worker: the router drops what a worker
    declares under another role's name; and a session holding a worker's password cannot dispatch."""
    port = free_port()
    endpoint = f"tls/localhost:{port}"
    with processes() as procs:
        procs.append(spawn(_router_args(certs, f"tls/127.0.0.1:{port}")))
        log = tmp_path / "as-api.log"
        as_api = [*worker_args(endpoint, DEP, "as-api", mode="client"), "--tls-ca", str(certs / "ca.pem")]
        as_api += ["--zenoh-user", "api", "--zenoh-password-file", str(certs / "api.password")]
        procs.append(spawn(as_api, log=log))
        wait_until(lambda: "connected to" in log.read_text(), 60, "the worker holding the api password")
        procs.append(spawn(_worker(certs, endpoint, "good", "worker.password")))
        with connected_pool([endpoint], DEP, wait_for=1, wait_s=40, security=_api(certs)) as pool:
            assert _served_by(pool, "job-roles", 10) == {"good"}
            seen = pool.session.liveliness().get(keys.workers_alive_pattern(DEP), timeout=5)
            assert [keys.worker_id_of(str(r.ok.key_expr)) for r in seen if r.ok is not None] == ["good"]
        # a session holding a worker's password cannot dispatch: the router drops its queries to workers
        worker_password = (certs / "worker.password").read_text().strip()
        as_worker = BusSecurity(tls_ca=certs / "ca.pem", user="worker", password=worker_password)
        with connected_pool([endpoint], DEP, security=as_worker) as pool:
            hello = codec.hello_request("rogue")
            replies = list(pool.session.get(keys.worker_eval(DEP, "good"), payload=hello, timeout=5))
            assert [r for r in replies if r.ok is not None] == []
