"""Real ``etamp serve`` and ``etamp coordinator`` processes for the tests of several processes on one
PostgreSQL store. Output goes to log files (a full pipe would stall a process); every process is stopped
at the end of its test (``Procs.close``)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import httpx

SCRIPTED = "tests.api.runner_support:make_runner"


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen[bytes]
    log: Path
    url: str | None = None

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def kill9(self) -> None:
        self.popen.send_signal(signal.SIGKILL)
        self.popen.wait(10)

    def terminate(self, timeout: float = 20) -> int:
        self.popen.send_signal(signal.SIGTERM)
        return self.popen.wait(timeout)


class Procs:
    def __init__(self, tmp: Path, db_url: str, *, env: dict[str, str] | None = None) -> None:
        self.tmp = tmp
        self.db_url = db_url
        self.env = {
            **os.environ,
            "ETAMP_PERSIST_INTERVAL_S": "0.05",
            "ETAMP_EVENT_INTERVAL_S": "0.02",
            **(env or {}),
        }
        self.procs: list[Proc] = []
        self.recordings = tmp / "recordings"  # shared by the API replicas and the coordinators

    def _start(self, name: str, args: list[str], env: dict[str, str] | None) -> Proc:
        log = self.tmp / f"{name}.log"
        out = open(log, "wb")  # noqa: SIM115 (the child writes to it)
        popen = subprocess.Popen(
            [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())", *args],
            env={**self.env, **(env or {})},
            stdout=out,
            stderr=subprocess.STDOUT,
        )
        out.close()
        proc = Proc(name, popen, log)
        self.procs.append(proc)
        return proc

    def api(self, name: str = "api", *, port: int = 0, env: dict[str, str] | None = None) -> Proc:
        proc = self._start(
            name,
            [
                "serve",
                "--db",
                self.db_url,
                "--coordinators",
                "0",
                "--port",
                str(port),
                "--data-dir",
                str(self.tmp / name),
                "--recordings-dir",
                str(self.recordings),
                "--log-level",
                "warning",
            ],
            env,
        )
        deadline = time.monotonic() + 30
        while proc.url is None:
            for line in proc.output().splitlines():
                if line.startswith("etamp serve: http://"):
                    proc.url = line.split()[2]
            assert proc.popen.poll() is None, f"{name} exited: {proc.output()}"
            assert time.monotonic() < deadline, f"{name} did not start: {proc.output()}"
            time.sleep(0.05)
        while True:
            try:
                if httpx.get(proc.url + "/health", timeout=2).status_code == 200:
                    return proc
            except httpx.TransportError:
                pass
            assert time.monotonic() < deadline and proc.popen.poll() is None, proc.output()
            time.sleep(0.05)

    def coordinator(
        self,
        name: str,
        *,
        lease_s: float = 6.0,  # renewed every 2 s: a loaded machine's delays never let it lapse by mistake
        env: dict[str, str] | None = None,
        extra: tuple[str, ...] = (),
        runner: str | None = SCRIPTED,
    ) -> Proc:
        args = [
            "coordinator",
            "--db",
            self.db_url,
            "--id",
            name,
            "--lease-s",
            str(lease_s),
            "--recordings-dir",
            str(self.recordings),
            "--log-level",
            "info",
            *extra,
        ]
        if runner is not None:
            args += ["--runner-factory", runner]
        proc = self._start(name, args, env)
        deadline = time.monotonic() + 60
        while f"etamp coordinator {name}:" not in proc.output():
            assert proc.popen.poll() is None, f"{name} exited: {proc.output()}"
            assert time.monotonic() < deadline, f"{name} did not start: {proc.output()}"
            time.sleep(0.05)
        return proc

    def close(self) -> None:
        for proc in self.procs:
            if proc.popen.poll() is None:
                proc.popen.send_signal(signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.popen.wait(20)
            except subprocess.TimeoutExpired:
                proc.popen.kill()
                proc.popen.wait(5)


def wait_for(predicate, timeout: float = 30, what: str = "condition", interval: float = 0.05):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)


def run_log(path: Path) -> list[tuple[int, str]]:
    """(pid, job id) per run started, in order (tests.api.runner_support)."""
    if not path.exists():
        return []
    return [(int(pid), job) for pid, job in (line.split() for line in path.read_text().splitlines() if line)]
