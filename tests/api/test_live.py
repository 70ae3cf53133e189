"""The live view over real HTTP with the real coordinator (SymK, the PW-UCT search, pybullet in-process):
a job's recording streamed as it is written, to viewers that came early, late, or several at once."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from services.coordinator.pipeline_runner import make_runner
from services.recording import read_recording
from tests.api.server_support import submit, wait_state

pytestmark = pytest.mark.timeout(240)

# an anytime job: it searches for its whole budget, so there is something to watch for that long
WATCHED = {
    "task": {"family": "transport", "bodies": 2, "seed": 1},
    "k": 20,
    "budget_s": 8,
    "stop": "budget",
    "in_flight": 1,
}


@pytest.fixture(scope="module")
def real_runner() -> Iterator[object]:
    runner = make_runner(workers=0)  # streams evaluated in the service's own process
    yield runner
    runner.close()


@pytest.fixture
def runner(real_runner: object) -> object:  # overrides the scripted stand-in of conftest.py
    return real_runner


class Viewer(threading.Thread):
    """A viewer as the relay sees one: reads the live stream to its end, noting when each piece came."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.pieces: list[tuple[float, int]] = []
        self.data = bytearray()
        self.headers: dict[str, str] = {}
        self.connected_at = 0.0
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            with (
                httpx.Client(timeout=httpx.Timeout(10.0, read=60.0)) as client,
                client.stream("GET", self.url) as resp,
            ):
                assert resp.status_code == 200, resp.read()
                self.connected_at = time.monotonic()
                self.headers = dict(resp.headers)
                for piece in resp.iter_raw():
                    self.pieces.append((time.monotonic(), len(piece)))
                    self.data += piece
        except BaseException as exc:  # reported by finish()
            self.error = exc

    def finish(self, timeout: float = 60.0) -> bytes:
        self.join(timeout)
        assert not self.is_alive(), "the live stream did not end with the job"
        assert self.error is None, self.error
        return bytes(self.data)


def _rows(data: bytes, tmp_path: Path, name: str):
    path = tmp_path / f"{name}.rrd"
    path.write_bytes(data)
    return read_recording(path)


def test_a_viewer_watches_a_job_grow_and_gets_the_whole_file(service, tmp_path) -> None:
    job_id = submit(service.client, **WATCHED)
    created = service.client.get(f"/jobs/{job_id}").json()
    assert created["links"]["live"] == f"/jobs/{job_id}/live.rrd"
    viewer = Viewer(service.url + created["links"]["live"])
    viewer.start()
    running = wait_state(service.client, job_id, "running", timeout=30)
    assert running["links"]["live"] == f"/jobs/{job_id}/live.rrd"
    data = viewer.finish()
    ended = time.monotonic()
    job = service.client.get(f"/jobs/{job_id}").json()
    assert job["state"] == "succeeded", job["reason"]
    assert job["links"]["live"] is None  # only while the job runs
    assert viewer.headers["content-type"] == "application/octet-stream"
    assert viewer.headers["x-etamp-live"] == "true"
    # the bytes came while the job ran, in many pieces over its budget, not in one lump at the end
    times = [t for t, _ in viewer.pieces]
    assert len(times) >= 10 and times[-1] - times[0] >= 4.0
    assert sum(1 for t in times if t < ended - 3.0) >= 5
    # what the viewer got is the finished file, byte for byte (the footer included)
    final = service.client.get(job["links"]["recording"]).content
    assert data == final
    content = _rows(data, tmp_path, "watched")
    assert content.complete and content.recording_id == job_id
    assert len(content.latest("search/tree", "GraphNodes:node_ids")) == job["progress"]["tree_nodes"]


def test_a_late_viewer_gets_everything_from_the_start(service, tmp_path) -> None:
    job_id = submit(service.client, **WATCHED)
    wait_state(service.client, job_id, "running", timeout=30)
    path = service.settings.recordings_path / f"{job_id}.rrd"
    deadline = time.monotonic() + 30
    while True:  # wait until the search has logged a tree of some size: the late viewers miss all of that
        try:
            early = _rows(path.read_bytes(), tmp_path, "before") if path.is_file() else None
        except ValueError:  # just opened: no recording in it yet
            early = None
        if early is not None and len(early.latest("search/tree", "GraphNodes:node_ids") or ()) >= 20:
            break
        assert time.monotonic() < deadline, "the recording did not grow"
        time.sleep(0.3)
    before = {e: len(rows) for e, rows in early.rows.items()}
    viewers = [Viewer(f"{service.url}/jobs/{job_id}/live.rrd") for _ in range(3)]
    for v in viewers:
        v.start()
    streams = [v.finish() for v in viewers]
    assert service.client.get(f"/jobs/{job_id}").json()["state"] == "succeeded"
    final = service.client.get(f"/jobs/{job_id}/recording").content
    assert all(s == final for s in streams)  # each of them: every byte, from byte 0
    late = _rows(streams[0], tmp_path, "late")
    for entity, n in before.items():  # every row logged before they connected is there
        assert len(late.rows.get(entity, [])) >= n, entity
    assert early.latest("search/skeletons", "TextDocument:text") is not None


def test_after_the_end_the_live_url_is_the_finished_file(service) -> None:
    job_id = submit(service.client, task={"family": "transport", "bodies": 1, "seed": 0}, k=5, budget_s=30)
    wait_state(service.client, job_id, {"succeeded", "failed"}, timeout=60)
    resp = service.client.get(f"/jobs/{job_id}/live.rrd")
    assert resp.status_code == 200 and resp.headers["x-etamp-live"] == "false"
    assert resp.content == service.client.get(f"/jobs/{job_id}/recording").content


def test_no_live_view_without_recordings(make_service, real_runner) -> None:
    live = make_service(real_runner, record=False)
    job_id = submit(live.client, task={"family": "transport", "bodies": 1, "seed": 0}, k=5, budget_s=30)
    assert live.client.get(f"/jobs/{job_id}").json()["links"]["live"] is None
    resp = live.client.get(f"/jobs/{job_id}/live.rrd")
    assert resp.status_code == 404 and "--no-record" in resp.json()["detail"]
    assert live.client.get("/jobs/nope/live.rrd").status_code == 404
    wait_state(live.client, job_id, {"succeeded", "failed"}, timeout=60)
