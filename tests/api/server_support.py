"""A real uvicorn server on a free loopback port, in a thread, plus small HTTP helpers for the tests."""

from __future__ import annotations

import json
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any

import httpx
import uvicorn
from fastapi import FastAPI

from api.app import create_app
from api.settings import Settings
from services.jobs.runner_protocol import JobRunner


@dataclass
class LiveService:
    settings: Settings
    runner: JobRunner
    server: uvicorn.Server
    thread: threading.Thread
    url: str
    client: httpx.Client

    def stop(self) -> None:
        """A graceful stop, like Ctrl-C on `etamp serve`."""
        self.client.close()
        self.server.should_exit = True
        self.thread.join(30)
        assert not self.thread.is_alive(), "the server did not stop"


def start_service(settings: Settings, runner: JobRunner, app: FastAPI | None = None) -> LiveService:
    app = app or create_app(settings, runner)
    sock = socket.socket()
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # as `etamp serve` does (api.cli._bind)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", timeout_graceful_shutdown=2))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("the service did not start")
        time.sleep(0.01)
    url = f"http://127.0.0.1:{port}"
    return LiveService(settings, runner, server, thread, url, httpx.Client(base_url=url, timeout=10))


def submit(client: httpx.Client, **overrides: Any) -> str:
    body = {"task": {"family": "transport", "bodies": 2, "seed": 1}, "k": 5, "budget_s": 30}
    body.update(overrides)
    resp = client.post("/jobs", json=body)
    assert resp.status_code == 202, resp.text
    return resp.json()["id"]


def wait_state(
    client: httpx.Client, job_id: str, states: set[str] | str, timeout: float = 20
) -> dict[str, Any]:
    states = {states} if isinstance(states, str) else states
    deadline = time.monotonic() + timeout
    while True:
        job = client.get(f"/jobs/{job_id}").json()
        if job["state"] in states:
            return job
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} is {job['state']}, not {states}, after {timeout} s")
        time.sleep(0.02)


def read_events(url: str, job_id: str, timeout: float = 20) -> list[tuple[str, dict[str, Any]]]:
    """All server-sent events of a job until the server closes the stream."""
    out: list[tuple[str, dict[str, Any]]] = []
    with (
        httpx.Client(base_url=url, timeout=timeout) as client,
        client.stream("GET", f"/jobs/{job_id}/events") as resp,
    ):
        assert resp.status_code == 200
        assert resp.headers["content-type"].startswith("text/event-stream")
        kind, data = "message", []
        for line in resp.iter_lines():
            if line == "":
                if data:
                    out.append((kind, json.loads("\n".join(data))))
                kind, data = "message", []
            elif line.startswith("event:"):
                kind = line[6:].strip()
            elif line.startswith("data:"):
                data.append(line[5:].strip())
    return out
