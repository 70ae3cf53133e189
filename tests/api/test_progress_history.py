"""A job's stored progress history: GET /jobs/{id}/progress during and after a real job, SSE resume with
Last-Event-ID (the store's side: tests/jobs/test_store_shared.py; the sampler's: tests/jobs/test_history.py).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator

import httpx
import pytest

from services.coordinator.pipeline_runner import make_runner
from tests.api.server_support import submit, wait_state

pytestmark = pytest.mark.timeout(240)

ANYTIME = {
    "task": {"family": "transport", "bodies": 1, "seed": 0},
    "k": 10,
    "budget_s": 6,
    "stop": "budget",
    "in_flight": 1,
}


@pytest.fixture(scope="module")
def real_runner() -> Iterator[object]:
    runner = make_runner(workers=0)
    yield runner
    runner.close()


@pytest.fixture
def runner(real_runner: object) -> object:  # the real coordinator instead of the scripted stand-in
    return real_runner


def _events(resp: httpx.Response, stop_after: int | None = None) -> list[tuple[str, str | None, dict]]:
    """(event, id, data) of an SSE response, until it ends or ``stop_after`` progress events with an id."""
    out: list[tuple[str, str | None, dict]] = []
    kind, eid, data = "message", None, []
    for line in resp.iter_lines():
        if line == "":
            if data:
                out.append((kind, eid, json.loads("\n".join(data))))
                if (
                    stop_after is not None
                    and sum(1 for k, i, _ in out if k == "progress" and i) >= stop_after
                ):
                    return out
            kind, eid, data = "message", None, []
        elif line.startswith("event:"):
            kind = line[6:].strip()
        elif line.startswith("id:"):
            eid = line[3:].strip()
        elif line.startswith("data:"):
            data.append(line[5:].strip())
    return out


def test_the_history_of_a_real_job_is_its_whole_curve(service) -> None:
    job_id = submit(service.client, **ANYTIME)
    wait_state(service.client, job_id, "running", timeout=30)
    deadline = time.monotonic() + 30
    while True:  # part of the curve, while the job runs
        during = service.client.get(f"/jobs/{job_id}/progress").json()
        if sum(1 for s in during["samples"] if s.get("phase") == "search") >= 2:
            break
        assert time.monotonic() < deadline and during["state"] == "running", during
        time.sleep(0.2)
    assert during["state"] == "running" and not during["complete"] and during["attempt"] == 1
    job = wait_state(service.client, job_id, {"succeeded", "failed"}, timeout=60)
    assert job["state"] == "succeeded", job["reason"]
    assert job["links"]["progress"] == f"/jobs/{job_id}/progress"
    history = service.client.get(job["links"]["progress"]).json()
    samples = history["samples"]
    assert history["complete"] and history["interval_s"] == pytest.approx(0.5)
    # throttled: at most one sample per interval over the run, not one per report (how many the run gets
    # depends on how long it searched on this machine: the sampling rule itself is the unit test below's)
    run_s = job["progress"]["elapsed_s"]
    assert 2 <= len(samples) <= run_s / history["interval_s"] + 6
    seqs = [s["seq"] for s in samples]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    elapsed = [s["elapsed_s"] for s in samples]
    assert elapsed == sorted(elapsed) and elapsed[-1] == pytest.approx(job["progress"]["elapsed_s"])
    assert samples[-1]["iterations"] == job["progress"]["iterations"]  # the curve reaches the job's end
    assert any(s.get("phase") == "search" and (s.get("tree_nodes") or 0) > 0 for s in samples)
    assert all("skeletons" not in s for s in samples)  # scalars only
    assert samples[: len(during["samples"])] == during["samples"]  # the same samples, kept
    newer = service.client.get(f"/jobs/{job_id}/progress", params={"after": during["next_after"]}).json()
    assert newer["samples"] == samples[len(during["samples"]) :]
    assert service.client.get(f"/jobs/{job_id}/progress", params={"after": -1}).status_code == 422
    assert service.client.get("/jobs/nope/progress").status_code == 404


def test_events_resume_after_the_last_event_id(service) -> None:
    job_id = submit(service.client, **ANYTIME)
    wait_state(service.client, job_id, "running", timeout=30)
    with httpx.Client(base_url=service.url, timeout=30) as client:
        with client.stream("GET", f"/jobs/{job_id}/events") as resp:
            first = _events(resp, stop_after=2)  # then the connection drops
        ids = [int(i) for k, i, _ in first if k == "progress" and i]
        assert first[0][0] == "snapshot" and len(ids) == 2

        def stored_after() -> int:  # samples stored since the connection dropped
            samples = service.client.get(f"/jobs/{job_id}/progress", params={"after": ids[-1]}).json()
            return len(samples["samples"])

        deadline = time.monotonic() + 60
        while stored_after() < 3:
            assert time.monotonic() < deadline, "no samples were stored after the stream dropped"
            time.sleep(0.05)
        with client.stream("GET", f"/jobs/{job_id}/events", headers={"Last-Event-ID": str(ids[-1])}) as resp:
            resumed = _events(resp)
    assert resumed[-1][0] == "end"
    stored = [s["seq"] for s in service.client.get(f"/jobs/{job_id}/progress").json()["samples"]]
    got = [int(i) for k, i, _ in resumed if k == "progress" and i]
    assert got and got == sorted(set(got))  # in order, none twice
    assert got == [s for s in stored if s > ids[-1]]  # every stored sample after the last seen, no gap
    replayed = next(d for k, i, d in resumed if k == "progress" and i)
    assert "iterations" in replayed and replayed["seq"] == got[0]
    # a client that resumes after the end gets what it missed, then the end
    with (
        httpx.Client(base_url=service.url, timeout=30) as client,
        client.stream("GET", f"/jobs/{job_id}/events", headers={"Last-Event-ID": str(stored[-3])}) as resp,
    ):
        late = _events(resp)
    assert [k for k, _, _ in late] == ["progress", "progress", "end"]
    # an id this service never sent starts afresh
    with (
        httpx.Client(base_url=service.url, timeout=30) as client,
        client.stream("GET", f"/jobs/{job_id}/events", headers={"Last-Event-ID": "not-a-number"}) as resp,
    ):
        assert [k for k, _, _ in _events(resp)] == ["end"]
