"""``etamp bench hardening``: the service's shutdown, supervision and submission-check figures (issue 17).

1. ``etamp serve --workers N``: seconds from SIGTERM until every process of its tree is gone, idle and with
   a job evaluating streams (target < 10 s); seconds from a ``kill -9`` of the service until its workers
   have exited by themselves.
2. A local worker killed with SIGKILL: seconds until its replacement runs, and until the pool has it live
   again (target < 5 s).
3. Each custom-scene defect of the issue: the time of a POST /jobs that the service answers with 422
   (median of ``--posts``; target < 50 ms), against the real app with a warm service.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import psutil

from bench import report

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]


class _Serve:
    def __init__(self, data_dir: Path, workers: int) -> None:
        env = {**os.environ, "PYTHONPATH": str(REPO), "RERUN_TELEMETRY": "false"}
        self.proc = subprocess.Popen(
            [
                *ETAMP,
                "serve",
                "--port",
                "0",
                "--workers",
                str(workers),
                "--data-dir",
                str(data_dir),
                "--log-level",
                "warning",
            ],
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            start_new_session=True,
        )
        line = self.proc.stdout.readline() if self.proc.stdout else ""
        if not line.startswith("etamp serve: http://"):
            raise RuntimeError(f"etamp serve did not start: {line!r}")
        self.client = httpx.Client(base_url=line.split()[2], timeout=10)
        self.wait_live(workers, 120)

    def wait_live(self, n: int, timeout_s: float) -> float:
        t0 = time.monotonic()
        while self.client.get("/health").json()["workers_live"] < n:
            if time.monotonic() - t0 > timeout_s:
                raise RuntimeError(f"{n} workers did not come up")
            time.sleep(0.02)
        return time.monotonic() - t0

    def tree(self) -> list[psutil.Process]:
        root = psutil.Process(self.proc.pid)
        return [root, *root.children(recursive=True)]

    def workers(self) -> dict[str, psutil.Process]:
        out = {}
        for p in psutil.Process(self.proc.pid).children():
            with contextlib.suppress(psutil.Error):
                cmd = p.cmdline()
                if "--id" in cmd:
                    out[cmd[cmd.index("--id") + 1]] = p
        return out

    def close(self) -> None:
        self.client.close()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)


def _gone(procs: list[psutil.Process], timeout_s: float = 60.0) -> float:
    t0 = time.monotonic()
    while any(p.is_running() and p.status() != psutil.STATUS_ZOMBIE for p in procs):
        if time.monotonic() - t0 > timeout_s:
            return float("inf")
        time.sleep(0.01)
    return time.monotonic() - t0


def _start_job(s: _Serve) -> None:
    job = s.client.post(
        "/jobs",
        json={
            "task": {"family": "transport", "bodies": 3, "seed": 2},
            "k": 20,
            "budget_s": 120,
            "stop": "budget",
        },
    ).json()["id"]
    deadline = time.monotonic() + 90
    while (s.client.get(f"/jobs/{job}").json()["progress"].get("evaluations") or 0) < 1:
        if time.monotonic() > deadline:
            raise RuntimeError("the job never evaluated a stream")
        time.sleep(0.05)


def lifecycle(workers: int, repeats: int) -> dict[str, Any]:
    rows: dict[str, list[float]] = {
        "sigterm_idle_s": [],
        "sigterm_job_s": [],
        "kill9_workers_gone_s": [],
        "respawn_running_s": [],
        "respawn_live_s": [],
    }
    with tempfile.TemporaryDirectory(prefix="etamp-bench-life-") as d:
        for i in range(repeats):
            for case in ("idle", "job"):
                s = _Serve(Path(d) / f"{case}{i}", workers)
                try:
                    if case == "job":
                        _start_job(s)
                    tree = s.tree()
                    s.proc.send_signal(signal.SIGTERM)
                    rows[f"sigterm_{case}_s"].append(_gone(tree))
                finally:
                    s.close()
            s = _Serve(Path(d) / f"kill{i}", workers)
            try:
                wid, victim = sorted(s.workers().items())[-1]
                victim.kill()
                t0 = time.monotonic()
                while (now := s.workers().get(wid)) is None or now.pid == victim.pid:
                    time.sleep(0.01)
                rows["respawn_running_s"].append(time.monotonic() - t0)
                s.wait_live(workers, 60)
                rows["respawn_live_s"].append(time.monotonic() - t0)
                procs = list(s.workers().values())
                s.proc.kill()
                rows["kill9_workers_gone_s"].append(_gone(procs))
            finally:
                s.close()
    out: dict[str, Any] = {k: statistics.median(v) for k, v in rows.items()}
    out["max"] = {k: max(v) for k, v in rows.items()}
    out["workers"], out["repeats"] = workers, repeats
    return out


def _defects() -> list[tuple[str, bytes]]:
    import copy

    from domains.registry import make_scene
    from domains.scene import scene_to_json

    base = {**scene_to_json(make_scene("transport", bodies=2, seed=1)), "family": "custom"}

    def job(edit: Any) -> bytes:
        scene = copy.deepcopy(base)
        edit(scene)
        return json.dumps({"task": {"family": "custom", "scene": scene}, "k": 5, "budget_s": 10}).encode()

    def overlap(s: dict[str, Any]) -> None:
        s["bodies"][1]["pose"], s["bodies"][1]["size"] = (
            list(s["bodies"][0]["pose"]),
            list(s["bodies"][0]["size"]),
        )

    def put(path: list[Any], value: Any) -> Any:
        def edit(s: dict[str, Any]) -> None:
            for p in path[:-1]:
                s = s[p]
            s[path[-1]] = value

        return edit

    return [
        ("NaN coordinate", job(put(["bodies", 0, "pose", 0], float("nan")))),
        ("Infinity coordinate", job(put(["bodies", 0, "pose", 1], float("inf")))),
        ("overlapping bodies", job(overlap)),
        ("empty body list", job(put(["bodies"], []))),
        ("goal: unknown object", job(put(["goal"], [["On", "body9", "region2"]]))),
        ("goal: unknown predicate", job(put(["goal"], [["Onn", "body1", "region2"]]))),
        ("empty goal", job(put(["goal"], []))),
        ("region on an unknown surface", job(put(["regions", 1, "surface"], "shelf9"))),
        ("bad body name", job(put(["bodies", 0, "name"], "Body 1"))),
        ("upper-case body name", job(put(["bodies", 0, "name"], "Body1"))),
        ("x = 1e308", job(put(["bodies", 0, "pose", 0], 1e308))),
        ("true for a coordinate", job(put(["bodies", 0, "pose", 3], True))),
        ("valid scene (202, for scale)", job(lambda s: None)),
    ]


def submission(posts: int) -> list[dict[str, Any]]:
    import uvicorn

    from api.app import create_app
    from api.settings import Settings
    from services.coordinator.pipeline_runner import make_runner

    with tempfile.TemporaryDirectory(prefix="etamp-bench-submit-") as d:
        runner = make_runner(workers=0)
        settings = Settings.load({}, data_dir=Path(d), record=False)
        server = uvicorn.Server(uvicorn.Config(create_app(settings, runner), log_level="warning"))
        sock = socket.socket()
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.bind(("127.0.0.1", 0))
        thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
        thread.start()
        while not server.started:
            time.sleep(0.01)
        rows = []
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{sock.getsockname()[1]}", timeout=30) as client:
                headers = {"content-type": "application/json"}
                client.get("/health")
                time.sleep(1.0)  # the service warms its checks up in the background at start
                for case, body in _defects():
                    times, status = [], None
                    for _ in range(posts):
                        t0 = time.perf_counter()
                        resp = client.post("/jobs", content=body, headers=headers)
                        times.append(time.perf_counter() - t0)
                        status = resp.status_code
                        if status == 202:
                            client.post(f"/jobs/{resp.json()['id']}/cancel", json={})
                    rows.append(
                        {
                            "case": case,
                            "status": status,
                            "median_ms": statistics.median(times) * 1e3,
                            "max_ms": max(times) * 1e3,
                        }
                    )
        finally:
            server.should_exit = True
            thread.join(30)
            runner.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="etamp bench hardening", description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=4, help="local workers of `etamp serve` (default 4)")
    ap.add_argument("--repeats", type=int, default=3, help="service starts per shutdown case (default 3)")
    ap.add_argument("--posts", type=int, default=20, help="POSTs per submission defect (default 20)")
    ap.add_argument("--write", action="store_true", help="also write bench/results/hardening.{md,json}")
    args = ap.parse_args(argv)
    life = lifecycle(args.workers, args.repeats)
    subs = submission(args.posts)
    md = [
        f"## Shutdown and supervision (`etamp serve --workers {args.workers}`, median of {args.repeats}, "
        "max in brackets)",
        "",
        report.columns_table(
            [
                {"what": k, "s": f"{life[k]:.2f} ({life['max'][k]:.2f})", "target": t}
                for k, t in (
                    ("sigterm_idle_s", "< 10 s"),
                    ("sigterm_job_s", "< 10 s"),
                    ("kill9_workers_gone_s", "-"),
                    ("respawn_running_s", "< 5 s"),
                    ("respawn_live_s", "< 5 s"),
                )
            ],
            [("what", "seconds until", "s"), ("s", "s", "s"), ("target", "target", "s")],
        ),
        "",
        "sigterm: every process of the tree gone (idle; with a job evaluating streams). kill9: the workers "
        "gone by themselves after a kill -9 of the service. respawn: "
        "a SIGKILLed worker's replacement running; live in the pool again.",
        "",
        f"## Submission checks (POST /jobs answered, median and max of {args.posts}; "
        "target < 50 ms for a 422)",
        "",
        report.columns_table(
            subs,
            [
                ("case", "defect", "s"),
                ("status", "status", "d"),
                ("median_ms", "median ms", ".1f"),
                ("max_ms", "max ms", ".1f"),
            ],
        ),
    ]
    text = "\n".join(md) + "\n"
    if args.write:
        data = {"lifecycle": life, "submission": subs, "args": vars(args)}
        report.write_table(RESULTS, "hardening", text, data)
    else:
        print(text)
    ok = (
        life["max"]["sigterm_job_s"] < 10
        and life["max"]["respawn_live_s"] < 5
        and all(r["median_ms"] < 50 for r in subs if r["status"] == 422)
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
