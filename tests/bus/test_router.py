"""``etamp router`` as a process: a listen address it cannot take is a message and exit code 2."""

from __future__ import annotations

import socket

import pytest

from tests.e2e.bus_support import processes, spawn

pytestmark = pytest.mark.timeout(60)


def test_router_reports_a_busy_port(tmp_path) -> None:
    with socket.socket() as s, processes() as procs:
        s.bind(("127.0.0.1", 0))
        s.listen()
        log = tmp_path / "router.log"
        procs.append(spawn(["router", "--listen", f"tcp/127.0.0.1:{s.getsockname()[1]}"], log=log))
        assert procs[0].wait(timeout=30) == 2
        text = log.read_text()
        assert "cannot listen on" in text and "--listen" in text and "Traceback" not in text
