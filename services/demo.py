"""``make demo``: the main job end to end, as a user runs it.

Starts ``etamp serve`` (API, coordinator and local worker processes), submits the 2-body transport job
with ``etamp submit``, follows it, prints the plan summary and where its recording is, and stops the
service. Everything stays under ``data/demo``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data" / "demo"
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]


def main() -> int:
    DATA.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONPATH": str(REPO), "RERUN_TELEMETRY": "false"}
    serve = subprocess.Popen(
        [*ETAMP, "serve", "--port", "0", "--workers", "2", "--data-dir", str(DATA)],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        url = _wait_for_url(serve)
        print(f"demo: service up at {url} (dashboard: {url}/)", flush=True)
        plan = DATA / "plan.json"
        submit = subprocess.run(
            [
                *ETAMP,
                "submit",
                "transport",
                "--bodies",
                "2",
                "--seed",
                "3",
                "--k",
                "50",
                "--budget",
                "60",
                "--url",
                url,
                "--out",
                str(plan),
            ],
            cwd=REPO,
            env=env,
        )
        if submit.returncode != 0:
            print("demo: the job did not succeed (see above)", file=sys.stderr)
            return submit.returncode
        _summary(plan)
        subprocess.run([*ETAMP, "validate", str(plan)], cwd=REPO, env=env, check=False)
        recording = DATA / "recordings" / f"{_last_job(url)}.rrd"
        print(f"demo: recording {recording}  (open it with: rerun {recording})")
        return 0
    finally:
        os.killpg(serve.pid, signal.SIGINT)
        try:
            serve.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(serve.pid, signal.SIGKILL)


def _wait_for_url(serve: subprocess.Popen[str], timeout_s: float = 120.0) -> str:
    deadline = time.monotonic() + timeout_s
    assert serve.stdout is not None
    for line in serve.stdout:
        if line.startswith("etamp serve: http://"):
            return line.split()[2]
        if time.monotonic() > deadline:
            break
    raise SystemExit("demo: etamp serve did not start (is the port or data/demo in use?)")


def _last_job(url: str) -> str:
    import httpx

    job_id: str = httpx.get(f"{url}/jobs", params={"limit": 1}, timeout=10).json()["items"][0]["id"]
    return job_id


def _summary(plan_path: Path) -> None:
    plan = json.loads(plan_path.read_text())
    print(
        f"demo: plan with {len(plan['actions'])} actions, cost {plan['cost']:.2f}, "
        f"found in {plan['time_s']:.2f} s"
    )
    for i, a in enumerate(plan["actions"], 1):
        print(f"  {i:2d}. {a['name']}({', '.join(a.get('args', []))})")
    print(f"demo: plan file {plan_path}")


if __name__ == "__main__":
    sys.exit(main())
