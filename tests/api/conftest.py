"""Fixtures of the service tests. ``runner`` is the coordinator stand-in; an end-to-end suite overrides
that one fixture with the real coordinator (services.coordinator.pipeline_runner.make_runner)
and reuses the rest."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from api.settings import Settings
from services.jobs.runner_protocol import JobRunner
from tests.api.runner_support import ScriptedRunner
from tests.api.server_support import LiveService, start_service


@pytest.fixture
def runner() -> Iterator[JobRunner]:
    r = ScriptedRunner(steps=4, step_s=0.01)
    yield r
    r.close()


@pytest.fixture
def data_dir(tmp_path: Path) -> Path:
    return tmp_path / "data"


@pytest.fixture
def make_service(data_dir: Path, runner: JobRunner) -> Iterator[Callable[..., LiveService]]:
    """make_service(runner=None, **settings) starts a service; all are stopped at the end of the test."""
    started: list[LiveService] = []

    def make(runner_: JobRunner | None = None, **overrides: Any) -> LiveService:
        overrides.setdefault("data_dir", data_dir)
        overrides.setdefault("persist_interval_s", 0.05)
        overrides.setdefault("event_interval_s", 0.02)
        settings = Settings.load({}, **overrides)
        live = start_service(settings, runner_ or runner)
        started.append(live)
        return live

    yield make
    for live in started:
        if live.thread.is_alive():
            live.stop()


@pytest.fixture
def service(make_service: Callable[..., LiveService]) -> LiveService:
    return make_service()
