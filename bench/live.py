"""``etamp bench live``: what watching a job costs the job, and how late a viewer sees it (issue 16).

1. **Relay cost.** Real jobs (``--tasks``, default transport-3 and cook-3; top-50 SymK skeletons, the
   PW-UCT search with one playout in flight, pybullet streams in the service's own process, recording
   on) through the real service (API, queue, store, live relay on uvicorn in this process), each with 0, 1
   and 5 viewers reading ``/jobs/{id}/live.rrd`` from its start (readers in another process, as viewers
   are). Runs are interleaved (0, 1, 5, 0, 1, 5, ...) so machine noise hits all alike. Reported: the
   median planning time (the job's own ``elapsed_s``) as a ratio to 0 viewers, and, steadier on a shared
   machine, CPU time: the event loop's thread (the API and the relay: all the relay's work runs there)
   and the planning (every other thread of the process plus the SymK subprocess); the relay's cost is
   the event loop's extra CPU time with viewers, as a share of the planning's CPU time. Every viewer must
   receive the finished file byte for byte.
2. **Latency** from a logged event to the browser: a job whose recording (the real ``JobRecording``,
   file sink and relay) logs one line every ``--latency-gap`` seconds, watched on its dashboard page in
   chromium (Playwright with /usr/bin/chromium); the page records when each piece of the live stream
   reaches the viewer. Latency = arrival of the first piece after an event - the event's log call.
   Without chromium, the same measured at an HTTP client.

Run: ``etamp bench live [--repeats 5] [--tasks transport-3 cook-3] [--viewers 1 5] [--events 20]``;
writes ``live.json`` and ``table.md`` to ``bench/results/<date>/live/`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx

from bench import report

RESULTS = Path(__file__).resolve().parent / "results"
TASKS = ("transport-3", "cook-3")
CHROMIUM = Path("/usr/bin/chromium")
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

# N viewers in one process (started and warm before the job is submitted, so its start-up costs the job
# nothing): each a thread streaming the live URL it reads on stdin to the end; prints bytes per viewer
READERS = """
import json, sys, threading, httpx
n = int(sys.argv[1])
print("ready", flush=True)
url = sys.stdin.readline().strip()
got = [0] * n
def read(i):
    with httpx.Client(timeout=httpx.Timeout(10.0, read=600.0)) as c, c.stream("GET", url) as r:
        for piece in r.iter_raw():
            got[i] += len(piece)
threads = [threading.Thread(target=read, args=(i,)) for i in range(n)]
for t in threads: t.start()
for t in threads: t.join()
print(json.dumps(got), flush=True)
"""


def _thread_cpu(thread: threading.Thread) -> float:
    """CPU seconds another thread of this process has used (its POSIX CPU-time clock: ns resolution)."""
    return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))


def _cpu() -> tuple[float, float]:
    """(CPU seconds of this process, of its finished children: the SymK runs)."""
    import resource

    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time(), children.ru_utime + children.ru_stime


class LatencyProbe:
    """A job runner whose recording logs one event every ``gap_s`` (and nothing else): the recording path of
    a job (JobRecording, its file sink, the relay, HTTP, the viewer) without the planner, so that every
    piece of the stream after an event is that event's."""

    def __init__(self, events: int, gap_s: float) -> None:
        self.events, self.gap_s = events, gap_s
        self.logged: dict[str, list[float]] = {}  # job id -> wall time of each event's log call
        self.ready = threading.Event()  # set by the bench when the viewer is connected

    def run(self, job_id, spec, *, progress, cancel, recording_path):
        from services.coordinator.spec import JobOutcome
        from services.recording import JobRecording

        rec = JobRecording(recording_path, job_id)
        times = self.logged.setdefault(job_id, [])
        try:
            self.ready.wait(120)
            time.sleep(3.0)  # the viewer has taken in the start of the recording and drawn it
            for i in range(self.events):
                if cancel.wait(self.gap_s):
                    break
                times.append(time.time())
                rec.event(f"latency probe {i}")
                progress({"phase": "probe", "events": i + 1, "elapsed_s": float(i)})
        finally:
            rec.close()
        return JobOutcome(status="succeeded", stats={"events": len(times)})

    def workers(self) -> list[dict[str, Any]]:
        return []

    def close(self) -> None:
        pass


class _Service:
    """The job service (create_app) on uvicorn, in a thread of this process, on a free loopback port."""

    def __init__(self, runner: Any, data_dir: Path) -> None:
        import socket

        import uvicorn

        from api.app import create_app
        from api.settings import Settings

        self.settings = Settings.load({}, data_dir=data_dir, max_running=1)
        sock = socket.socket()
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.bind(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{sock.getsockname()[1]}"
        self.server = uvicorn.Server(
            uvicorn.Config(
                create_app(self.settings, runner), log_level="warning", timeout_graceful_shutdown=2
            )
        )
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [sock]}, daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the service did not start")
            time.sleep(0.01)
        self.client = httpx.Client(base_url=self.url, timeout=30)

    def stop(self) -> None:
        self.client.close()
        self.server.should_exit = True
        self.thread.join(30)


def _service(runner: Any, data_dir: Path) -> _Service:
    return _Service(runner, data_dir)


def _job(task: str) -> dict[str, Any]:
    family, bodies = task.rsplit("-", 1)
    return {
        "task": {"family": family, "bodies": int(bodies), "seed": 1},
        "k": 50,
        "budget_s": 120,
        "stop": "first",
        "seed": 0,
        "in_flight": 1,
    }


def relay_cost(tasks: list[str], viewers: list[int], repeats: int, tmp: Path) -> list[dict[str, Any]]:
    from services.coordinator.pipeline_runner import make_runner

    runner = make_runner(workers=0)
    service = _service(runner, tmp / "relay")
    rows: dict[tuple[str, int], list[dict[str, float]]] = {}
    try:
        _run_job(service, _job("transport-1"), 0)  # warm-up: the first job of a process pays one-off costs
        for r in range(repeats):
            for task in tasks:
                for n in [0, *viewers]:
                    run = _run_job(service, _job(task), n)
                    rows.setdefault((task, n), []).append(run)
                    print(
                        f"  {task} viewers {n} run {r + 1}: planning {run['planning_s']:.2f} s, "
                        f"cpu {run['cpu_s']:.2f} s",
                        file=sys.stderr,
                        flush=True,
                    )
    finally:
        service.stop()
        runner.close()
    out = []
    for task in tasks:
        base = rows[(task, 0)]
        for n in [0, *viewers]:
            runs = rows[(task, n)]
            # paired: each run against the 0-viewer run of its own round (a shared machine's load drifts
            # between rounds far more than between the three runs of one round)
            paired = {
                k: statistics.median(x[k] / b[k] for x, b in zip(runs, base, strict=True))
                for k in ("planning_s", "cpu_s")
            }
            loop_base = statistics.median(x["loop_cpu_s"] for x in base)
            loop = statistics.median(x["loop_cpu_s"] for x in runs)
            planning_cpu = statistics.median(x["planning_cpu_s"] for x in base)
            out.append(
                {
                    "task": task,
                    "viewers": n,
                    "runs": len(runs),
                    "planning_s": statistics.median(x["planning_s"] for x in runs),
                    "cpu_s": statistics.median(x["cpu_s"] for x in runs),
                    "planning_ratio": paired["planning_s"],
                    "cpu_ratio": paired["cpu_s"],
                    "loop_cpu_s": loop,
                    "planning_cpu_s": statistics.median(x["planning_cpu_s"] for x in runs),
                    "relay_share": (loop - loop_base) / planning_cpu,
                    "planning_all_s": [x["planning_s"] for x in runs],
                    "cpu_all_s": [x["cpu_s"] for x in runs],
                    "recording_kb": statistics.median(x["bytes"] for x in runs) / 1024,
                    "relayed_mb": statistics.median(x["relayed"] for x in runs) / 2**20,
                }
            )
    return out


def _run_job(service: Any, body: dict[str, Any], viewers: int) -> dict[str, float]:
    readers = None
    if viewers:
        readers = subprocess.Popen(
            [sys.executable, "-c", READERS, str(viewers)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        if readers.stdout.readline().strip() != "ready":
            raise RuntimeError("the viewers' process did not start")
    loop0, (cpu0, kids0) = _thread_cpu(service.thread), _cpu()
    job_id = service.client.post("/jobs", json=body).json()["id"]
    if readers is not None:
        readers.stdin.write(f"{service.url}/jobs/{job_id}/live.rrd\n")
        readers.stdin.flush()
    while (job := service.client.get(f"/jobs/{job_id}").json())["state"] in ("queued", "running"):
        time.sleep(0.05)
    loop = _thread_cpu(service.thread) - loop0
    cpu, kids = (now - then for now, then in zip(_cpu(), (cpu0, kids0), strict=True))
    if job["state"] != "succeeded":
        raise RuntimeError(f"job {job_id} {job['state']}: {job['reason']}")
    size = (service.settings.recordings_path / f"{job_id}.rrd").stat().st_size
    relayed = 0
    if readers is not None:
        got = json.loads(readers.communicate(timeout=60)[0].strip().splitlines()[-1])
        if got != [size] * viewers:
            raise RuntimeError(f"a viewer of job {job_id} got {got} bytes, the file has {size}")
        relayed = sum(got)
    return {
        "planning_s": float(job["progress"]["elapsed_s"]),
        "cpu_s": cpu,
        "loop_cpu_s": loop,
        "planning_cpu_s": cpu - loop + kids,
        "bytes": size,
        "relayed": relayed,
    }


def latency(events: int, gap_s: float, tmp: Path, browser: bool) -> dict[str, Any]:
    probe = LatencyProbe(events, gap_s)
    service = _service(probe, tmp / ("latency-browser" if browser else "latency-client"))
    try:
        job_id = service.client.post("/jobs", json=_job("transport-1")).json()["id"]
        arrivals = (
            _browser_arrivals(service, job_id, probe) if browser else _client_arrivals(service, job_id, probe)
        )
    finally:
        service.stop()
    logged = probe.logged[job_id]
    lat = []
    for t in logged:
        after = [a for a in arrivals if a >= t]
        if after:
            lat.append(min(after) - t)
    if not lat:
        raise RuntimeError("no piece of the live stream arrived after an event")
    lat.sort()
    return {
        "where": "browser (chromium, the dashboard's embedded viewer)" if browser else "HTTP client",
        "events": len(logged),
        "received": len(lat),
        "median_s": statistics.median(lat),
        "p90_s": lat[min(len(lat) - 1, int(0.9 * len(lat)))],
        "max_s": lat[-1],
        "gap_s": gap_s,
    }


def _client_arrivals(service: Any, job_id: str, probe: LatencyProbe) -> list[float]:
    arrivals: list[float] = []
    with (
        httpx.Client(timeout=httpx.Timeout(10.0, read=600.0)) as c,
        c.stream("GET", f"{service.url}/jobs/{job_id}/live.rrd") as resp,
    ):
        probe.ready.set()
        for _ in resp.iter_raw():
            arrivals.append(time.time())
    return arrivals


# in every frame of the page: the live stream's body, passed on to the viewer piece by piece, with the
# wall time each piece arrived
ARRIVALS = """
(() => {
  window.__liveArrivals = [];
  const realFetch = window.fetch.bind(window);
  window.fetch = async (input, init) => {
    const url = String(input instanceof Request ? input.url : input);
    const response = await realFetch(input, init);
    if (!url.includes("/live.rrd") || !response.body) return response;
    const reader = response.body.getReader();
    const body = new ReadableStream({
      async pull(controller) {
        const { done, value } = await reader.read();
        if (done) { controller.close(); return; }
        window.__liveArrivals.push(Date.now() / 1000);
        controller.enqueue(value);
      },
    });
    return new Response(body, {
      status: response.status, statusText: response.statusText, headers: response.headers,
    });
  };
})();
"""


def _browser_arrivals(service: Any, job_id: str, probe: LatencyProbe) -> list[float]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            context = browser.new_context(viewport={"width": 1360, "height": 900})
            context.add_init_script(ARRIVALS)
            page = context.new_page()
            page.goto(f"{service.url}/ui/jobs/{job_id}")
            deadline = time.monotonic() + 120
            while not (frames := [f for f in page.frames if "/viewer/" in f.url]):
                if time.monotonic() > deadline:
                    raise RuntimeError("the job page never opened the viewer")
                page.wait_for_timeout(100)
            frame = frames[0]
            frame.wait_for_function(
                "window.__liveArrivals && window.__liveArrivals.length > 0", timeout=120_000
            )
            probe.ready.set()
            while service.client.get(f"/jobs/{job_id}").json()["state"] in ("queued", "running"):
                page.wait_for_timeout(200)
            return list(frame.evaluate("window.__liveArrivals"))
        finally:
            browser.close()


def table(cost: list[dict[str, Any]], lat: list[dict[str, Any]], command: str) -> str:
    lines = [
        "# The live view's cost and latency (issue 16)",
        "",
        f"Command: `{command}`",
        "",
        "Planning (wall): the job's own elapsed_s "
        "(the skeleton stage and the search), median, and its ratio:",
        "the median over rounds of each run against the 0-viewer run of its round "
        "(runs go 0, 1, 5 viewers per",
        "round). CPU: the event loop's thread (API and relay: the relay's work all runs there) and the",
        "planning (the process's other threads plus the SymK subprocess), medians; relay share: the loop's",
        "extra CPU with viewers over the planning's CPU. All in this one run. Targets: the relay adds < 5%",
        "(1 viewer), 5 viewers < 5%.",
        "",
        report.markdown_table(
            [
                *("task", "viewers", "runs", "planning (s)", "ratio", "planning CPU (s)", "loop CPU (s)"),
                *("relay share", "recording (KiB)", "relayed (MiB)"),
            ],
            (
                [
                    r["task"],
                    r["viewers"],
                    r["runs"],
                    f"{r['planning_s']:.2f}",
                    f"{r['planning_ratio']:.3f}",
                    f"{r['planning_cpu_s']:.2f}",
                    f"{r['loop_cpu_s']:.3f}",
                    f"{r['relay_share']:+.2%}",
                    f"{r['recording_kb']:.0f}",
                    f"{r['relayed_mb']:.1f}",
                ]
                for r in cost
            ),
            "lrrrrrrrrr",
        ),
        "",
        "Latency from a logged event (its log call) to the first piece of the live stream after it, at an",
        "HTTP client and in chromium (the dashboard's job page; a piece counts when the embedded viewer",
        "takes it from the stream, so a viewer busy drawing adds its delay). Target < 1 s.",
        "",
        report.markdown_table(
            ["where", "events", "median (ms)", "p90 (ms)", "max (ms)"],
            (
                [x["where"], x["received"], *(f"{x[k] * 1e3:.0f}" for k in ("median_s", "p90_s", "max_s"))]
                for x in lat
            ),
            "lrrrr",
        ),
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="etamp bench live", description=__doc__.splitlines()[0])
    p.add_argument(
        "--tasks",
        nargs="+",
        default=list(TASKS),
        help=f"tasks of the relay-cost runs (default {' '.join(TASKS)})",
    )
    p.add_argument(
        "--viewers", nargs="+", type=int, default=[1, 5], help="viewer counts against 0 (default 1 5)"
    )
    p.add_argument("--repeats", type=int, default=5, help="runs per task and viewer count (default 5)")
    p.add_argument("--events", type=int, default=20, help="events of the latency probe (default 20)")
    p.add_argument(
        "--latency-gap", type=float, default=1.0, help="seconds between two probe events (default 1)"
    )
    p.add_argument(
        "--no-browser", action="store_true", help="measure the latency at an HTTP client, not chromium"
    )
    p.add_argument(
        "--out", type=Path, default=None, help="results directory (default bench/results/<date>/live)"
    )
    args = p.parse_args(argv)
    if args.repeats < 1 or any(n < 1 for n in args.viewers) or args.events < 1:
        print("error: --repeats, --viewers and --events must be >= 1", file=sys.stderr)
        return 2
    command = "etamp bench live " + " ".join(argv if argv is not None else sys.argv[1:])
    browser = not args.no_browser and CHROMIUM.exists()
    os.environ.setdefault("RERUN_TELEMETRY", "false")
    with tempfile.TemporaryDirectory(prefix="etamp-bench-live-") as d:
        tmp = Path(d)
        print("latency ...", file=sys.stderr, flush=True)
        lat = [latency(args.events, args.latency_gap, tmp, False)]
        if browser:
            lat.append(latency(args.events, args.latency_gap, tmp, True))
        print("relay cost ...", file=sys.stderr, flush=True)
        cost = relay_cost(args.tasks, args.viewers, args.repeats, tmp)
    out = args.out or RESULTS / dt.date.today().isoformat() / "live"
    data = {"relay_cost": cost, "latency": lat, "command": command, "machine": report.machine()}
    report.write_table(out, "table", table(cost, lat, command), data, data_name="live")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
