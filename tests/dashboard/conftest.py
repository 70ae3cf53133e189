"""Fixtures: a real uvicorn server with the API and the dashboard, driven by a swappable job runner, and
Debian's chromium through Playwright (never a downloaded browser)."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from services.bus.config import free_port
from tests.dashboard.runner_support import RecordingRunner

CHROMIUM = Path("/usr/bin/chromium")
# how long a browser test waits for a condition before it fails: a bound, never a duration waited out. The
# software-rendered viewer and the page share 2 cores with the whole suite; at a load average of 12 the
# default 5 s (and 30 s) ran out while the page was merely slow
PATIENCE_MS = 90_000
REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "artifacts" / "dashboard"
CHROMIUM_ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@dataclass
class Server:
    url: str
    runner: RecordingRunner
    data_dir: Path


def viewer_directory() -> Path:
    from dashboard.viewer import viewer_dir

    path = viewer_dir()
    return path if path.is_absolute() else REPO / path


@pytest.fixture(scope="module")
def runner() -> RecordingRunner:
    """The job runner behind the service: swap for the coordinator's runner to test end to end."""
    return RecordingRunner()


@contextmanager
def serve(runner: RecordingRunner, data_dir: Path, viewer: Path) -> Iterator[Server]:
    """The API (create_app) with the dashboard mounted, on a real uvicorn server on a free loopback port."""
    import uvicorn

    from api.app import create_app
    from api.settings import Settings
    from dashboard.mount import mount_dashboard

    settings = Settings(
        data_dir=data_dir, max_running=2, persist_interval_s=0.2, event_interval_s=0.05, shutdown_grace_s=2.0
    )
    app = create_app(settings, runner)
    mount_dashboard(app, viewer_directory=viewer)
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, name="dashboard-test-server", daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("the test server did not start")
        time.sleep(0.05)
    try:
        yield Server(url=f"http://127.0.0.1:{port}", runner=runner, data_dir=data_dir)
    finally:
        server.should_exit = True
        thread.join(15)


@pytest.fixture(scope="module")
def server(runner: RecordingRunner, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with serve(runner, tmp_path_factory.mktemp("service"), viewer_directory()) as running:
        yield running


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if not CHROMIUM.exists():
        pytest.skip(
            f"{CHROMIUM} is missing: install Debian's chromium (apt-get install chromium) "
            "to run browser tests"
        )
    from playwright.sync_api import sync_playwright

    os.environ.setdefault("RERUN_TELEMETRY", "false")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture
def page(browser) -> Iterator[object]:
    """A fresh page whose console errors and uncaught exceptions (in any frame) are in ``page.errors``."""
    from playwright.sync_api import expect

    context = browser.new_context(viewport={"width": 1360, "height": 900})
    context.set_default_timeout(PATIENCE_MS)  # wait_for_function, clicks, fills ...
    expect.set_options(timeout=PATIENCE_MS)  # ... and every expect() without its own timeout
    page = context.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(f"console.{m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"uncaught: {e}"))
    page.errors = errors
    try:
        yield page
    finally:
        context.close()


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS
