"""Hosts: a router in the root network namespace, workers in two namespaces joined to it by veth pairs.

Needs root and ``ip netns``; skipped cleanly otherwise. The namespaces and veths (addresses 10.231.x.y/30,
created here and nowhere else) are always deleted, even when the test fails.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time

import pytest

from services.bus.config import free_port
from services.bus.pool import connected_pool
from services.coordinator.local_workers import ETAMP
from services.planner.evaluation import EvalRequest
from tests.e2e.bus_support import REPO, SLEEP_SCENE, processes, spawn, wait_until, worker_args

pytestmark = [pytest.mark.netns, pytest.mark.timeout(120)]
DEP = "t-hosts"


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=10)


def _netns_available() -> str | None:
    if os.geteuid() != 0:
        return "needs root for network namespaces"
    if shutil.which("ip") is None:
        return "`ip` (iproute2) is not installed"
    probe = f"etb-probe-{os.getpid()}"
    try:
        if _ip("netns", "add", probe, check=False).returncode != 0:
            return "`ip netns add` is not permitted here"
    finally:
        _ip("netns", "del", probe, check=False)
    return None


@pytest.fixture
def hosts():
    """Two 'hosts' (namespaces) with a /30 link each to the root namespace; yields [(ns, host_ip, ns_ip)]."""
    why = _netns_available()
    if why:
        pytest.skip(why)
    tag = os.getpid() % 100000
    made: list[tuple[str, str]] = []  # (namespace, root-side veth)
    links = []
    try:
        for i, name in enumerate("ab", start=1):
            ns, host_if, ns_if = f"etb-{tag}-{name}", f"etb{tag}{name}h", f"etb{tag}{name}n"
            net = 10 + (tag % 120) * 2 + i  # a third octet per run and host (10..251)
            host_ip, ns_ip = f"10.231.{net}.1", f"10.231.{net}.2"
            _ip("netns", "add", ns)
            made.append((ns, host_if))
            _ip("link", "add", host_if, "type", "veth", "peer", "name", ns_if)
            _ip("link", "set", ns_if, "netns", ns)
            _ip("addr", "add", f"{host_ip}/30", "dev", host_if)
            _ip("link", "set", host_if, "up")
            _ip("-n", ns, "addr", "add", f"{ns_ip}/30", "dev", ns_if)
            _ip("-n", ns, "link", "set", ns_if, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
            links.append((ns, host_ip, ns_ip, host_if))
        yield links
    finally:
        for ns, host_if in made:
            _ip("link", "del", host_if, check=False)
            _ip("netns", "del", ns, check=False)


def test_workers_in_two_namespaces_serve_through_a_router(hosts) -> None:
    port = free_port()
    listen = [f"tcp/{host_ip}:{port}" for _, host_ip, _, _ in hosts] + [f"tcp/127.0.0.1:{port}"]
    with processes() as procs:
        # an isolated network of test namespaces: plain TCP off loopback is a choice made here
        procs.append(spawn(["router", "--insecure", *[a for ep in listen for a in ("--listen", ep)]]))
        for ns, host_ip, _, _ in hosts:
            # the worker runs inside the namespace: it can reach the router only over its veth
            cmd = worker_args(f"tcp/{host_ip}:{port}", DEP, f"{ns}-w", mode="client")
            procs.append(
                subprocess.Popen(
                    ["ip", "netns", "exec", ns, *ETAMP, *cmd],
                    cwd=REPO,
                    env={**os.environ, "PYTHONPATH": str(REPO)},
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                )
            )
        with connected_pool(
            [f"tcp/127.0.0.1:{port}"], DEP, wait_for=2, wait_s=40, request_timeout_s=10
        ) as pool:
            job = pool.bind_job("job-hosts", SLEEP_SCENE)
            reqs = [EvalRequest("sleep", (10,), None, seed=i) for i in range(60)]
            results = [f.result(timeout=30) for f in [job.submit(r) for r in reqs]]
            assert all(r.ok for r in results)
            per_worker = pool.stats()["per_worker_completed"]
            assert set(per_worker) == {f"{ns}-w" for ns, *_ in hosts}
            assert min(per_worker.values()) > 0, per_worker
            # pull host a's cable: its worker is dropped by the lease and host b does the rest
            ns_a, host_if_a = hosts[0][0], hosts[0][3]
            futs = [job.submit(EvalRequest("sleep", (20,), None, seed=100 + i)) for i in range(60)]
            wait_until(lambda: pool.stats()["completed"] >= 70, 20, "some completions")
            _ip("link", "set", host_if_a, "down")
            t0 = time.monotonic()
            wait_until(
                lambda: not {w["id"]: w for w in pool.workers()}[f"{ns_a}-w"]["alive"],
                15,
                "the lost host's worker to be dropped",
            )
            dropped_after = time.monotonic() - t0
            assert all(f.result(timeout=30).ok for f in futs)
            assert dropped_after < 8
            assert pool.stats()["workers_alive"] == 1
        for p in procs:
            p.send_signal(signal.SIGTERM)
