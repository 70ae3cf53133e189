"""Watching jobs in chromium with the real coordinator behind the API: the live view of a running job, the
switch to the finished file, the stored progress curve, and custom scenes from the form.

Screenshots go to artifacts/dashboard/ (gitignored)."""

from __future__ import annotations

import base64
import json
import time
from pathlib import Path

import httpx
import pytest

from services.coordinator.pipeline_runner import make_runner
from services.recording import read_recording
from tests.dashboard.test_browser import PATIENCE_S, expect, open_index, viewer_frame, wait_state

pytestmark = [pytest.mark.browser, pytest.mark.timeout(900)]  # a bound: see conftest.PATIENCE_MS

# runs for its whole budget (anytime): a job to watch (the software-rendered viewer is slow, on a busy machine
# very slow); the live test ends it with a cancel once it has seen enough, however long that took
LONG_JOB = {
    "task": {"family": "transport", "bodies": 2, "seed": 1},
    "k": 20,
    "budget_s": 900,
    "stop": "budget",
    "in_flight": 1,
}
SAVE = """(() => {
    try {
        const bytes = window._handle.save_recording();
        let text = "";
        for (let i = 0; i < bytes.length; i += 0x8000)
            text += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
        return btoa(text);
    } catch (e) { return null; }
})()"""


@pytest.fixture(scope="module")
def runner():  # the real coordinator instead of the scripted runner
    real = make_runner(workers=0)  # streams evaluated in the service's own process
    yield real
    real.close()


def viewer_content(frame, tmp_path: Path, name: str):
    """What the embedded viewer holds right now (its recording, encoded by the viewer itself), read back."""
    encoded = frame.evaluate(SAVE)
    if not encoded:
        return None
    path = tmp_path / f"{name}.rrd"
    path.write_bytes(base64.b64decode(encoded))
    return read_recording(path)


def tree_size(content) -> int:
    nodes = content.latest("search/tree", "GraphNodes:node_ids") if content is not None else None
    return len(nodes or ())


def test_a_running_job_is_watched_live_then_shown_from_its_file(server, page, artifacts, tmp_path) -> None:
    streams: list[tuple[str, int]] = []
    page.on(
        "response",
        lambda r: streams.append((r.url, r.status)) if ".rrd" in r.url or "/recording" in r.url else None,
    )
    job_id = httpx.post(f"{server.url}/jobs", json=LONG_JOB).json()["id"]
    wait_state(server, job_id, {"running"})
    page.goto(f"{server.url}/ui/jobs/{job_id}")
    # the page first loads the viewer's assets (software-rendered here): on a busy machine past 5 s
    expect()(page.locator("#viewer")).to_have_attribute("data-source", "live")
    expect()(page.locator("#viewer-live")).to_be_visible()
    live_url = f"{server.url}/jobs/{job_id}/live.rrd"
    assert page.locator("#viewer").get_attribute("data-url") == live_url
    frame = viewer_frame(page)
    frame.wait_for_function("window._handle !== undefined")
    frame.evaluate("window.__sameViewer = true")  # gone if the viewer reloads

    # before the job ends: the viewer is connected to the live stream, and what it holds grows (each read
    # of the viewer's recording costs it a moment: read it every few seconds until the tree grew)
    frame.wait_for_function(
        "(() => { try { return window._handle.save_recording().length > 100000 } "
        "catch (e) { return false } })()",
        polling=2000,
        timeout=PATIENCE_S * 1000,
    )
    deadline = time.monotonic() + PATIENCE_S
    while tree_size(first := viewer_content(frame, tmp_path, "live-1")) == 0:
        assert time.monotonic() < deadline, "no search tree in the live viewer"
        page.wait_for_timeout(2000)
    deadline = time.monotonic() + PATIENCE_S
    while tree_size(second := viewer_content(frame, tmp_path, "live-2")) <= tree_size(first):
        assert time.monotonic() < deadline, "the tree did not grow in the live viewer"
        page.wait_for_timeout(2000)
    running = httpx.get(f"{server.url}/jobs/{job_id}").json()
    assert running["state"] == "running", (
        "the job ended before the live view could be checked: raise its budget"
    )
    assert tree_size(second) > tree_size(first) > 0, "the tree did not grow in the live viewer"
    assert (
        len(second.entities) >= len(first.entities) and "world/robot/panda_hand/visual_0" in second.entities
    )
    assert (live_url, 200) in streams
    page.screenshot(path=str(artifacts / "live-job.png"), full_page=True)

    # the end (a cancel: the job would search for its whole budget): the same viewer, without a reload,
    # opens the finished file; the page does not reload either
    page.evaluate("window.__samePage = true")
    assert httpx.post(f"{server.url}/jobs/{job_id}/cancel", json={}).status_code == 200
    final = wait_state(server, job_id, {"cancelled", "succeeded", "failed"})
    assert final["state"] == "cancelled", final["reason"]
    expect()(page.locator("#viewer")).to_have_attribute("data-source", "recording")
    expect()(page.locator("#viewer-live")).to_be_hidden()
    assert page.evaluate("window.__samePage") is True
    assert frame.evaluate("window.__sameViewer") is True
    deadline = time.monotonic() + PATIENCE_S
    while not any(url.endswith(f"/jobs/{job_id}/recording") and status == 200 for url, status in streams):
        assert time.monotonic() < deadline, f"the viewer never fetched the finished file: {streams}"
        page.wait_for_timeout(200)
    file_content = read_recording(server.data_dir / "recordings" / f"{job_id}.rrd")
    # the viewer loads the file at its own pace (software-rendered, on a busy machine slowly): wait while
    # what it shows keeps growing towards the file's tree, and fail only once it stalls for PATIENCE_S
    deadline, seen = time.monotonic() + PATIENCE_S, -1
    while (shown_size := tree_size(shown := viewer_content(frame, tmp_path, "final"))) != tree_size(
        file_content
    ):
        if shown_size > seen:
            deadline, seen = time.monotonic() + PATIENCE_S, shown_size
        assert time.monotonic() < deadline, (shown_size, tree_size(file_content))
        page.wait_for_timeout(2000)  # each read of the viewer's recording costs it a moment
    # the tree's size as the file tells it (a snapshot shows at most 5000 nodes; the count is of all)
    assert shown.latest("metrics/progress/tree_nodes", "Scalars:scalars") == [
        float(final["progress"]["tree_nodes"])
    ]
    expect()(page.locator("#recording-download")).to_have_attribute("href", f"/jobs/{job_id}/recording")
    assert int(page.locator("#chart").get_attribute("data-points")) >= 10
    page.screenshot(path=str(artifacts / "live-job-ended.png"), full_page=True)
    assert page.errors == []


def test_the_whole_curve_is_drawn_when_the_page_is_opened_after_the_end(server, page) -> None:
    body = {**LONG_JOB, "budget_s": 8}
    job_id = httpx.post(f"{server.url}/jobs", json=body).json()["id"]
    wait_state(server, job_id, {"succeeded"}, timeout_s=2 * PATIENCE_S)
    history = httpx.get(f"{server.url}/jobs/{job_id}/progress").json()["samples"]
    drawable = {
        s["elapsed_s"]
        for s in history
        if isinstance(s.get("tree_nodes"), int) or isinstance(s.get("best_reward"), float)
    }
    # however many samples the run left (how long it searched depends on the machine's load; the sampling
    # rule is tests/api/test_progress_history.py's), the page draws all of them
    assert len(drawable) >= 2, history
    page.goto(f"{server.url}/ui/jobs/{job_id}")
    expect()(page.locator("#job-state .badge")).to_have_text("succeeded")
    expect()(page.locator("#chart")).to_have_attribute("data-points", str(len(drawable)))
    path = page.locator("path[data-series=tree_nodes]").get_attribute("d")
    assert path.count("L") >= len(drawable) - 2  # one segment per sample that has the tree's size
    expect()(page.locator("#chart-note")).to_be_hidden()
    assert page.errors == []


def test_a_custom_scene_from_the_form_previewed_then_planned(server, page, artifacts, tmp_path) -> None:
    open_index(page, server)
    page.select_option("#f-family", "custom")
    expect()(page.locator("#f-bodies")).to_be_hidden()
    scene_box = page.locator("#f-task-scene")
    expect()(scene_box).to_be_visible()
    page.click("#f-task-scene-example")  # the transport scene to start from
    expect()(scene_box).not_to_have_value("")
    scene = json.loads(scene_box.input_value())
    assert scene["family"] == "custom" and len(scene["bodies"]) == 2
    page.click("#f-preview-button")
    preview = page.locator("#f-preview-frame")
    expect()(preview).to_be_visible()
    frame = viewer_frame(page)
    frame.wait_for_function("window._handle !== undefined")
    deadline = time.monotonic() + PATIENCE_S
    while (
        content := viewer_content(frame, tmp_path, "preview")
    ) is None or "world/bodies/body2/geometry" not in content.entities:
        assert time.monotonic() < deadline, "the preview never showed the scene"
        page.wait_for_timeout(250)
    assert "world/robot/panda_hand/visual_0" in content.entities
    page.screenshot(path=str(artifacts / "custom-preview.png"), full_page=True)

    before = httpx.get(f"{server.url}/jobs").json()["total"]
    page.fill("#f-budget", "60")
    page.click("#f-submit")
    job_id = page.locator("#form-ok a").inner_text()
    job = wait_state(server, job_id, {"succeeded", "failed"}, timeout_s=2 * PATIENCE_S)
    assert job["state"] == "succeeded", job["reason"]
    assert (
        job["spec"]["task"]["family"] == "custom"
        and job["spec"]["task"]["scene"]["bodies"] == scene["bodies"]
    )
    assert httpx.get(f"{server.url}/jobs").json()["total"] == before + 1
    expect()(page.locator(f'tr[data-job-id="{job_id}"] td.state .badge')).to_have_text("succeeded")
    assert page.errors == []


def test_a_custom_scene_with_errors_shows_them_at_the_field(server, page, artifacts) -> None:
    open_index(page, server)
    page.select_option("#f-family", "custom")
    page.click("#f-task-scene-example")
    scene_box = page.locator("#f-task-scene")
    expect()(scene_box).not_to_have_value("")
    scene = json.loads(scene_box.input_value())
    error = page.locator(".field:has(#f-task-scene) .field-error")
    before = httpx.get(f"{server.url}/jobs").json()["total"]

    # not JSON: said as you type, with the line
    scene_box.fill('{"family": "custom",\n  "bodies": [}')
    expect()(error).to_contain_text("not JSON: line 2")
    # against the schema of GET /tasks: a size with two numbers, an unknown field
    bad = json.loads(json.dumps(scene))
    bad["bodies"][1]["size"] = [0.05, 0.05]
    bad["colour"] = "red"
    scene_box.fill(json.dumps(bad, indent=2))
    expect()(error).to_contain_text("bodies[1].size: expected at least 3 items, got 2")
    expect()(error).to_contain_text('unknown field "colour"')
    expect()(scene_box).to_have_attribute("aria-invalid", "true")
    page.click("#f-submit")
    expect()(error).to_contain_text("bodies[1].size")
    page.screenshot(path=str(artifacts / "custom-invalid.png"), full_page=True)

    # valid for the schema, but the planner's rules reject it: body1 floats; the API says so at the field
    floating = json.loads(json.dumps(scene))
    floating["bodies"][0]["pose"][2] += 0.3
    checks = scene_box.get_attribute("data-checked")
    scene_box.fill(json.dumps(floating, indent=2))
    # the check as you type ran (once you paused) and has nothing to say: the schema allows it
    expect()(scene_box).not_to_have_attribute("data-checked", checks or "")
    expect()(error).to_be_hidden()
    page.click("#f-submit")
    expect()(error).to_contain_text("floats")
    expect()(page.locator("#form-error")).to_be_hidden()
    page.click("#f-preview-button")
    expect()(error).to_contain_text("body1")
    expect()(page.locator("#f-preview")).to_be_hidden()
    assert httpx.get(f"{server.url}/jobs").json()["total"] == before  # nothing was queued
    assert [e for e in page.errors if "status of 422" not in e] == []
