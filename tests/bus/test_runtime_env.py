"""An empty ZENOH_RUNTIME (Zenoh panics opening a session with one) is refused with a message, by the
library's config and by `etamp worker` and `etamp router` before anything opens."""

from __future__ import annotations

import os
import subprocess

import pytest

from services.bus.config import BusConfig
from services.coordinator.local_workers import ETAMP


def test_the_config_refuses_an_empty_runtime(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ZENOH_RUNTIME", "")
    with pytest.raises(ValueError, match="ZENOH_RUNTIME is set but empty"):
        BusConfig(connect=("tcp/127.0.0.1:1",), mode="client").to_zenoh()


@pytest.mark.parametrize(
    "args", [["worker", "--connect", "tcp/127.0.0.1:1"], ["router", "--listen", "tcp/127.0.0.1:1"]]
)
def test_the_commands_refuse_an_empty_runtime(args: list[str]) -> None:
    env = {**os.environ, "ZENOH_RUNTIME": ""}
    result = subprocess.run([*ETAMP, *args], capture_output=True, text=True, timeout=60, env=env)
    assert result.returncode == 2, result.stderr
    assert "ZENOH_RUNTIME is set but empty" in result.stderr and "Traceback" not in result.stderr
