"""`etamp plan --view` and `etamp submit --view`: the native Rerun viewer on the job's live stream.

There is no display here, so the viewer runs as ``rerun URL --save FILE``: the real binary, connected to
the live stream, writing what it receives instead of drawing it."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from api.settings import Settings
from services.bus.config import free_port
from services.cli import main
from services.coordinator.pipeline_runner import make_runner
from services.recording import read_recording
from services.recording.native import has_display, rerun_binary, viewer_command
from tests.api.server_support import start_service, wait_state

REPO = Path(__file__).resolve().parents[2]
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]
pytestmark = pytest.mark.timeout(240)


def _port_in_use(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _saving_viewer(out: Path) -> tuple[str, int]:
    """A viewer command that receives the stream without a window: the wheel's binary with --save."""
    port = free_port()  # its own gRPC server: not rerun's default 9876, which another test may hold
    return f"{rerun_binary()} --save {out} --port {port}", port


def test_the_viewer_command_opens_the_url_on_loopback() -> None:
    cmd = viewer_command("rerun+http://127.0.0.1:5/proxy")
    assert cmd == [str(rerun_binary()), "--bind", "127.0.0.1", "rerun+http://127.0.0.1:5/proxy"]
    assert viewer_command("http://h/jobs/x/live.rrd", "rerun --memory-limit 2GB")[-3:] == [
        "--bind",
        "127.0.0.1",
        "http://h/jobs/x/live.rrd",
    ]
    assert (
        viewer_command("u", "rerun --bind 0.0.0.0")[-1] == "u"
        and viewer_command("u", "rerun --bind 0.0.0.0").count("--bind") == 1
    )
    assert (
        not has_display({})
        and has_display({"DISPLAY": ":0"})
        and has_display({"WAYLAND_DISPLAY": "wayland-0"})
    )


def test_plan_view_serves_the_job_live_to_the_viewer_until_it_is_stopped(tmp_path: Path) -> None:
    saved = tmp_path / "viewer.rrd"
    viewer, port = _saving_viewer(saved)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(REPO)
    proc = subprocess.Popen(
        [
            *ETAMP,
            "plan",
            "transport",
            "--bodies",
            "2",
            "--seed",
            "1",
            "--record",
            str(tmp_path / "plan.rrd"),
            "--view",
            "--viewer",
            viewer,
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        lines = []
        deadline = time.monotonic() + 180
        while not any("stays open" in line for line in lines):  # planned; now it waits for the viewer
            assert proc.poll() is None, "".join(lines) + proc.stdout.read()
            assert time.monotonic() < deadline, "".join(lines)
            lines.append(proc.stderr.readline())
        opened = next(line for line in lines if line.startswith("opening the Rerun viewer"))
        assert "--bind 127.0.0.1 rerun+http://127.0.0.1:" in opened and opened.rstrip().endswith("/proxy")
        assert _port_in_use(port)  # the viewer is up, connected to the plan's own live server
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)  # like Ctrl-C: the command stops its viewer and ends
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130
    assert "status: succeeded" in out
    deadline = time.monotonic() + 10
    while _port_in_use(port):
        assert time.monotonic() < deadline, "the viewer outlived the command"
        time.sleep(0.1)
    shown = read_recording(saved)  # what the viewer received over the live stream
    on_disk = read_recording(tmp_path / "plan.rrd")  # and the file --record wrote alongside
    assert on_disk.complete
    assert shown.latest("search/tree", "GraphNodes:node_ids") == on_disk.latest(
        "search/tree", "GraphNodes:node_ids"
    )
    assert (
        len(shown.column("log/plan", "TextLog:text")) == len(on_disk.column("log/plan", "TextLog:text")) > 0
    )
    assert "world/robot/panda_hand/visual_0" in shown.entities


def test_plan_view_without_a_display_says_where_to_watch(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(REPO)
    res = subprocess.run(
        [*ETAMP, "plan", "transport", "--bodies", "1", "--view"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=200,
    )
    assert res.returncode == 0, res.stderr
    assert (
        "no display to open the Rerun viewer on; watch from another machine with: rerun rerun+http://127.0.0.1:"
        in res.stderr
    )
    assert "status: succeeded" in res.stdout


def test_view_flags_that_do_not_go_together(capsys) -> None:
    assert main(["plan", "transport", "--viewer", "rerun"]) == 2
    assert "add --view" in capsys.readouterr().err
    assert main(["submit", "transport", "--view", "--no-follow"]) == 2
    assert "drop --no-follow" in capsys.readouterr().err


@pytest.fixture(scope="module")
def real_runner() -> Iterator[object]:
    runner = make_runner(workers=0)
    yield runner
    runner.close()


@pytest.fixture
def make_service(real_runner, tmp_path):
    started = []

    def make(**overrides):
        settings = Settings.load({}, data_dir=tmp_path / f"data{len(started)}", **overrides)
        started.append(start_service(settings, real_runner))
        return started[-1]

    yield make
    for service in started:
        service.stop()


def test_submit_view_watches_the_job_s_live_stream(make_service, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    service = make_service()
    saved = tmp_path / "viewer.rrd"
    viewer, _port = _saving_viewer(saved)
    rc = main(
        [
            "submit",
            "transport",
            "--bodies",
            "2",
            "--seed",
            "1",
            "--budget",
            "6",
            "--stop",
            "budget",
            "--in-flight",
            "1",
            "--url",
            service.url,
            "--view",
            "--viewer",
            viewer,
        ]
    )
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    job = service.client.get("/jobs").json()["items"][0]
    assert f"--bind 127.0.0.1 {service.url}/jobs/{job['id']}/live.rrd" in captured.err
    # the live stream ended with the job, the viewer with it, and it had received the whole recording
    shown = read_recording(saved)
    finished = read_recording(service.settings.recordings_path / f"{job['id']}.rrd")
    assert shown.recording_id == job["id"]
    assert shown.latest("search/tree", "GraphNodes:node_ids") == finished.latest(
        "search/tree", "GraphNodes:node_ids"
    )
    assert shown.latest("metrics/progress/tree_nodes", "Scalars:scalars") == [
        float(job["progress"]["tree_nodes"])
    ]


def test_submit_view_needs_recordings(make_service, capsys) -> None:
    service = make_service(record=False)
    rc = main(["submit", "transport", "--bodies", "1", "--url", service.url, "--view"])
    assert rc == 2 and "writes no recordings" in capsys.readouterr().err
    job = service.client.get("/jobs").json()["items"][0]
    wait_state(service.client, job["id"], {"succeeded", "failed"}, timeout=60)
