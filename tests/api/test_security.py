"""Who may use the service: the token, the host check, the cross-site rule, and docs served locally."""

from __future__ import annotations

import subprocess
import sys

import httpx
import pytest

from services.coordinator.local_workers import REPO
from tests.api.server_support import submit, wait_state

TOKEN = "tok-" + "x" * 28
JOB = {"task": {"family": "transport", "bodies": 2}, "k": 5}


def test_without_a_token_loopback_works_as_before(service):
    assert service.client.post("/jobs", json=JOB).status_code == 202
    assert service.client.get("/jobs").status_code == 200


def test_with_a_token_every_write_needs_it(make_service):
    live = make_service(token=TOKEN)
    resp = live.client.post("/jobs", json=JOB)
    assert resp.status_code == 401 and "API token" in resp.json()["detail"]
    assert resp.headers["www-authenticate"].startswith("Bearer")
    wrong = live.client.post("/jobs", json=JOB, headers={"Authorization": "Bearer " + "y" * 32})
    assert wrong.status_code == 401 and "wrong" in wrong.json()["detail"]
    ok = live.client.post("/jobs", json=JOB, headers={"Authorization": f"Bearer {TOKEN}"})
    assert ok.status_code == 202
    job_id = ok.json()["id"]
    # loopback: reads need no token; the cancel (a write) does
    assert live.client.get(f"/jobs/{job_id}").status_code == 200
    assert live.client.post(f"/jobs/{job_id}/cancel", json={}).status_code == 401
    assert live.client.get("/jobs").json()["total"] == 1


def test_beyond_loopback_reads_need_the_token_too_but_probes_and_docs_do_not(make_service):
    live = make_service(token=TOKEN, host="0.0.0.0")
    assert live.client.get("/jobs").status_code == 401
    assert live.client.get("/workers").status_code == 401
    for public in ("/health", "/health/ready", "/docs", "/openapi.json", "/login", "/"):
        assert live.client.get(public).status_code in (200, 503), public
    auth = {"Authorization": f"Bearer {TOKEN}"}
    assert live.client.get("/jobs", headers=auth).status_code == 200


def test_the_dashboard_logs_in_with_a_cookie(make_service):
    live = make_service(token=TOKEN, host="0.0.0.0")
    with httpx.Client(base_url=live.url, timeout=10) as browser:
        bad = browser.post("/auth/login", json={"token": "z" * 32})
        assert bad.status_code == 401
        login = browser.post("/auth/login", json={"token": TOKEN})
        assert login.status_code == 204
        cookie = login.headers["set-cookie"].lower()
        assert "httponly" in cookie and "samesite=strict" in cookie
        assert browser.get("/jobs").status_code == 200  # the cookie is sent from now on
        job_id = browser.post("/jobs", json=JOB).json()["id"]
        assert browser.post(f"/jobs/{job_id}/cancel", json={}).status_code == 200
        browser.post("/auth/logout", json={})
        browser.cookies.clear()
        assert browser.get("/jobs").status_code == 401


def test_a_cross_site_cancel_is_refused(service):
    job_id = submit(service.client)
    # a form POST or a fetch with a text body: what another page can make a browser send without a preflight
    for headers in (
        {},
        {"content-type": "application/x-www-form-urlencoded"},
        {"content-type": "text/plain"},
    ):
        resp = service.client.post(f"/jobs/{job_id}/cancel", content=b"x=1", headers=headers)
        assert resp.status_code == 415, headers
        assert "X-Requested-With" in resp.json()["detail"]
    assert service.client.get(f"/jobs/{job_id}").json()["cancel_requested"] is False
    # the dashboard's way: a custom header (any body), or a JSON body
    resp = service.client.post(f"/jobs/{job_id}/cancel", headers={"X-Requested-With": "etamp-dashboard"})
    assert resp.status_code in (200, 409)


def test_a_cancel_body_must_be_an_empty_object(service):
    job_id = submit(service.client)
    resp = service.client.post(f"/jobs/{job_id}/cancel", json={"why": "bored"})
    assert resp.status_code == 422 and "why" in resp.json()["message"]


@pytest.mark.parametrize("host", ["evil.example", "rebound.attacker.test:8000", "127.0.0.2"])
def test_an_unknown_host_header_is_refused(service, host):
    resp = service.client.get("/jobs", headers={"Host": host})
    assert resp.status_code == 400
    assert "does not serve the host" in resp.json()["detail"] and "--allowed-host" in resp.json()["detail"]


@pytest.mark.parametrize("host", ["localhost", "127.0.0.1", "LOCALHOST:8000"])
def test_loopback_host_headers_are_served(service, host):
    assert service.client.get("/health", headers={"Host": host}).status_code == 200


def test_allowed_hosts_can_be_configured(make_service):
    live = make_service(allowed_hosts=("etamp.lab",))
    assert live.client.get("/health", headers={"Host": "etamp.lab:8000"}).status_code == 200
    assert live.client.get("/health").status_code == 400  # 127.0.0.1 is no longer among them


def test_swagger_ui_is_served_by_the_service_itself(service):
    page = service.client.get("/docs").text
    assert "/docs/assets/swagger-ui-bundle.js" in page and "/docs/assets/swagger-ui.css" in page
    assert "cdn" not in page.lower() and "https://" not in page.split("<body>")[0]
    for asset in ("swagger-ui-bundle.js", "swagger-ui.css", "redoc.standalone.js"):
        resp = service.client.get(f"/docs/assets/{asset}")
        assert resp.status_code == 200 and len(resp.content) > 10_000, asset
    assert "/docs/assets/redoc.standalone.js" in service.client.get("/redoc").text


def _serve(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    cmd = [
        sys.executable,
        "-c",
        "import sys; from services.cli import main; sys.exit(main())",
        "serve",
        "--port",
        "0",
        "--runner-factory",
        "tests.api.runner_support:make_runner",
        *args,
    ]
    return subprocess.run(
        cmd,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
        env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO), **(env or {})},
    )


def test_serve_refuses_a_public_address_without_a_token(tmp_path):
    result = _serve("--host", "0.0.0.0", "--data-dir", str(tmp_path))
    assert result.returncode == 2
    assert "reachable from other machines" in result.stderr and "--token-file" in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(("content", "words"), [("", "is empty"), ("short", "at least 16 characters")])
def test_serve_refuses_a_bad_token_file(tmp_path, content, words):
    token = tmp_path / "token"
    token.write_text(content)
    result = _serve("--token-file", str(token), "--data-dir", str(tmp_path / "d"))
    assert result.returncode == 2 and words in result.stderr, result.stderr
    assert content not in ("short",) or "short" not in result.stderr  # the token is never echoed


def test_submit_with_and_without_the_token(make_service, tmp_path, capsys, monkeypatch):
    from services.cli import main

    live = make_service(token=TOKEN)
    monkeypatch.delenv("ETAMP_TOKEN", raising=False)
    assert main(["submit", "transport", "--url", live.url, "--no-follow"]) == 2
    assert "--token-file" in capsys.readouterr().err
    token = tmp_path / "token"
    token.write_text(TOKEN + "\n")
    assert main(["submit", "transport", "--url", live.url, "--token-file", str(token)]) == 0
    assert "succeeded" in capsys.readouterr().out
    monkeypatch.setenv("ETAMP_TOKEN", TOKEN)
    assert main(["submit", "transport", "--url", live.url, "--no-follow"]) == 0
    job = live.client.get("/jobs").json()["items"][0]
    wait_state(live.client, job["id"], "succeeded")


def test_serve_on_every_ipv6_address_answers_at_the_bracketed_loopback(tmp_path):
    """`etamp serve --host :: --token-file T`, then `curl -g http://[::1]:P/health` (issue 24: the host
    check cut '[::1]:P' at its first ':' and answered 400 "Invalid host header")."""
    token = tmp_path / "token"
    token.write_text(TOKEN)
    cmd = [
        sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())",
        "serve", "--host", "::", "--port", "0", "--token-file", str(token), "--data-dir", str(tmp_path / "d"),
        "--runner-factory", "tests.api.runner_support:make_runner", "--log-level", "warning",
    ]  # fmt: skip
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("etamp serve: http://"), line + proc.stderr.read()
        port = int(line.split()[2].rsplit(":", 1)[1])
        url = f"http://[::1]:{port}"
        health = httpx.get(f"{url}/health", timeout=10)
        assert health.status_code == 200, health.text
        assert health.json()["status"] == "ok"
        headers = {"Authorization": f"Bearer {TOKEN}"}
        jobs = httpx.get(f"{url}/jobs", headers=headers, timeout=10)
        assert jobs.status_code == 200, jobs.text
        assert httpx.get(f"{url}/jobs", timeout=10).status_code == 401, "off loopback, reads need the token"
        other = httpx.get(f"{url}/health", headers={"Host": "[fe80::dead]:1"}, timeout=10)
        assert other.status_code == 400 and "--allowed-host fe80::dead" in other.json()["detail"]
    finally:
        proc.terminate()
        proc.wait(20)
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
