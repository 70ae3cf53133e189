"""Shared test configuration: every test runs from the repository root with the repo on sys.path."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("RERUN_TELEMETRY", "false")


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO
