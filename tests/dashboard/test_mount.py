"""mount_dashboard on the real API app: pages, static files, config, the viewer's files and recordings."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from api.app import create_app
from api.settings import Settings
from dashboard.mount import mount_dashboard
from dashboard.viewer.extract import OFFLINE_GUARD
from tests.dashboard.conftest import viewer_directory
from tests.dashboard.runner_support import RecordingRunner


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    settings = Settings(data_dir=tmp_path_factory.mktemp("service"), event_interval_s=0.0)
    app = create_app(settings, RecordingRunner(steps=2, step_s=0.01))
    mount_dashboard(app, viewer_directory=viewer_directory())
    with TestClient(
        app, base_url="http://127.0.0.1"
    ) as client:  # a Host the service serves (not "testserver")
        yield client


def test_pages_and_their_static_files(client: TestClient) -> None:
    index = client.get("/")
    assert index.status_code == 200 and index.headers["content-type"].startswith("text/html")
    assert 'id="job-form"' in index.text and "/ui/static/js/index.js" in index.text
    job = client.get("/ui/jobs/abc123")
    assert job.status_code == 200 and 'id="viewer"' in job.text
    assert client.get("/ui/jobs/bad%20id!").status_code == 404
    for name in (
        "style.css",
        "js/api.js",
        "js/index.js",
        "js/form.js",
        "js/jobs.js",
        "js/workers.js",
        "js/job.js",
        "js/chart.js",
        "js/plan.js",
    ):
        response = client.get(f"/ui/static/{name}")
        assert response.status_code == 200, name
        if name.endswith(".js"):
            assert "javascript" in response.headers["content-type"]
    assert client.get("/ui/static/../mount.py").status_code == 404


def test_pages_load_nothing_from_other_origins(client: TestClient) -> None:
    for path in ("/", "/ui/jobs/x", "/ui/static/style.css"):
        text = client.get(path).text
        assert "http://" not in text and "https://" not in text, path


def test_config_names_the_recording_routes(client: TestClient) -> None:
    config = client.get("/ui/config.json").json()
    assert config["recordings_url"] == "/jobs/{id}/recording"
    assert config["viewer_url"] == "/viewer/"
    assert config["viewer_recording_url"] == "/viewer/recordings/{id}.rrd"


def test_viewer_files_are_served_from_the_cache(client: TestClient) -> None:
    index = client.get("/viewer/")
    assert index.status_code == 200 and OFFLINE_GUARD in index.text and "re_viewer.js" in index.text
    assert client.get("/viewer/index.html").text == index.text
    assert client.get("/ui/viewer.json").json() == {"available": True, "rerun_version": "0.41.0"}
    wasm = client.get("/viewer/re_viewer_bg.wasm")
    assert wasm.headers["content-type"] == "application/wasm" and wasm.content[:4] == b"\0asm"
    js = client.get("/viewer/re_viewer.js")
    assert "javascript" in js.headers["content-type"]
    again = client.get("/viewer/re_viewer_bg.wasm", headers={"If-None-Match": wasm.headers["etag"]})
    assert again.status_code == 304 and again.content == b""  # revalidated, not downloaded again
    assert (
        client.get("/viewer/re_viewer.js", headers={"If-None-Match": wasm.headers["etag"]}).status_code == 200
    )
    redirect = client.get("/viewer?url=http%3A%2F%2Fx%2Fa.rrd", follow_redirects=False)
    assert (
        redirect.status_code == 307 and redirect.headers["location"] == "/viewer/?url=http%3A%2F%2Fx%2Fa.rrd"
    )
    for name in ("manifest.json", "nope.js", "../mount.py", "%2e%2e/mount.py"):
        assert client.get(f"/viewer/{name}").status_code == 404, name


def test_viewer_recording_url_redirects_to_the_jobs_recording(client: TestClient) -> None:
    created = client.post("/jobs", json={"task": {"family": "transport", "bodies": 1, "seed": 0}})
    assert created.status_code == 202
    job_id = created.json()["id"]
    deadline = time.monotonic() + 20
    while client.get(f"/jobs/{job_id}").json()["state"] != "succeeded":
        assert time.monotonic() < deadline, "the test job did not finish"
        time.sleep(0.05)
    redirect = client.get(f"/viewer/recordings/{job_id}.rrd", follow_redirects=False)
    assert redirect.status_code == 307 and redirect.headers["location"] == f"/jobs/{job_id}/recording"
    rrd = client.get(f"/viewer/recordings/{job_id}.rrd")
    assert rrd.status_code == 200 and rrd.content[:4] == b"RRF2"  # a real Rerun file
    assert client.get("/viewer/recordings/no-such-job.rrd").status_code == 404
    assert client.get("/viewer/recordings/bad%20id.rrd", follow_redirects=False).status_code == 404


def test_an_unavailable_viewer_is_a_clear_503(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    from dashboard.viewer import extract

    def missing() -> None:
        raise extract.ViewerUnavailable("no `rerun` binary found; install the rerun-sdk wheel")

    monkeypatch.setattr("dashboard.viewer.cache.find_rerun_binary", missing)
    app = FastAPI()
    mount_dashboard(app, viewer_directory=tmp_path / "empty")
    response = TestClient(app).get("/viewer/")
    assert response.status_code == 503
    assert "rerun-sdk" in response.json()["detail"]
    status = TestClient(app).get("/ui/viewer.json").json()
    assert status["available"] is False and "rerun-sdk" in status["detail"]
    assert TestClient(app).get("/").status_code == 200  # the pages still work


def test_recordings_url_must_have_an_id_placeholder() -> None:
    with pytest.raises(ValueError, match=r"\{id\}"):
        mount_dashboard(FastAPI(), recordings_url="/jobs/recording")


def test_custom_recordings_url(tmp_path) -> None:
    app = FastAPI()
    mount_dashboard(app, recordings_url="/files/{id}.rrd", viewer_directory=tmp_path / "v")
    client = TestClient(app)
    assert client.get("/ui/config.json").json()["recordings_url"] == "/files/{id}.rrd"
    response = client.get("/viewer/recordings/j1.rrd", follow_redirects=False)
    assert response.headers["location"] == "/files/j1.rrd"


def test_viewer_cache_goes_under_the_services_data_dir(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ETAMP_VIEWER_DIR", raising=False)
    app = FastAPI()
    mount_dashboard(app, data_dir=tmp_path)
    assert TestClient(app).get("/ui/viewer.json").json()["available"] is True
    assert (tmp_path / "cache" / "rerun-web-viewer" / "0.41.0" / "re_viewer_bg.wasm").is_file()
