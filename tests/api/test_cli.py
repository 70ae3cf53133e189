"""`etamp submit` against a live service, and `etamp serve`'s configuration errors."""

from __future__ import annotations

import json

import pytest

from api.settings import Settings, SettingsError
from services.bus.config import free_port
from services.cli import main
from tests.api.runner_support import ScriptedRunner


def test_submit_follows_and_writes_the_plan(service, tmp_path, capsys):
    out = tmp_path / "plan.json"
    rc = main(
        [
            "submit",
            "transport",
            "--bodies",
            "2",
            "--seed",
            "3",
            "--k",
            "7",
            "--search-seed",
            "2",
            "--url",
            service.url,
            "--out",
            str(out),
        ]
    )
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "succeeded" in captured.out and "cost 12.0, 3 actions" in captured.out
    assert f"{service.url}/jobs/" in captured.out and "/recording" in captured.out
    plan = json.loads(out.read_text())
    assert plan["task"] == {"family": "transport", "bodies": 2, "seed": 3}
    job = service.client.get("/jobs").json()["items"][0]
    assert job["spec"]["k"] == 7 and job["spec"]["seed"] == 2 and job["state"] == "succeeded"


def test_submit_shows_the_rejected_fields(service, capsys):
    rc = main(["submit", "transport", "--bodies", "9", "--k", "0", "--url", service.url])
    err = capsys.readouterr().err
    assert rc == 2
    assert "--bodies (task.bodies): Input should be less than or equal to 6" in err
    assert "--k (k): Input should be greater than or equal to 1" in err


def test_submit_no_follow(service, capsys):
    assert main(["submit", "regrasp", "--no-follow", "--url", service.url]) == 0
    assert "queued" in capsys.readouterr().out


def test_submit_reports_a_failed_job(make_service, capsys):
    live = make_service(ScriptedRunner(fail_seeds=frozenset({9})))
    rc = main(["submit", "cook", "--search-seed", "9", "--url", live.url])
    assert rc == 1
    assert "failed" in capsys.readouterr().out


def test_submit_to_an_unreachable_service(capsys):
    port = free_port()  # nothing listens there
    rc = main(["submit", "transport", "--url", f"http://127.0.0.1:{port}"])
    assert rc == 2
    assert "cannot reach the service" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["submit", "custom"], "custom needs --scene"),
        (["submit", "regrasp", "--bodies", "2"], "regrasp has a fixed scene"),
        (["submit", "transport", "--scene", "x.json"], "--scene is only for the custom family"),
    ],
)
def test_submit_argument_errors(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_settings_env_then_flags():
    s = Settings.load({"ETAMP_PORT": "9001", "ETAMP_MAX_RUNNING": "3", "ETAMP_HOST": ""}, max_running=5)
    assert s.port == 9001 and s.max_running == 5 and s.host == "127.0.0.1"
    with pytest.raises(SettingsError, match="ETAMP_ON_RESTART='later'"):
        Settings.load({"ETAMP_ON_RESTART": "later"})
    with pytest.raises(SettingsError, match="--max-running=0"):
        Settings.load({}, max_running=0)


def test_serve_without_a_coordinator_says_what_is_missing(tmp_path, capsys):
    rc = main(
        [
            "serve",
            "--port",
            "0",
            "--data-dir",
            str(tmp_path),
            "--runner-factory",
            "no_such_module:make_runner",
        ]
    )
    assert rc == 2
    assert "cannot import the job runner 'no_such_module:make_runner'" in capsys.readouterr().err
