"""The dashboard in a real browser (Debian's chromium via Playwright) against a real uvicorn server.

Screenshots go to artifacts/dashboard/ (gitignored)."""

from __future__ import annotations

import io
import time
from urllib.parse import parse_qs, urlsplit

import httpx
import pytest

from tests.dashboard.conftest import PATIENCE_MS, serve
from tests.dashboard.runner_support import FAIL_REASON, RecordingRunner

pytestmark = [pytest.mark.browser, pytest.mark.timeout(400)]  # a bound: see conftest.PATIENCE_MS


def expect():
    from playwright.sync_api import expect as playwright_expect

    return playwright_expect


PATIENCE_S = PATIENCE_MS / 1000


def wait_state(server, job_id: str, states: set[str], timeout_s: float = PATIENCE_S) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        job = httpx.get(f"{server.url}/jobs/{job_id}").json()
        if job["state"] in states:
            return job
        assert time.monotonic() < deadline, f"job {job_id} stayed {job['state']}"
        time.sleep(0.05)


def open_index(page, server) -> None:
    page.goto(server.url + "/")
    expect()(page.locator("#f-family option[value=transport]")).to_be_attached()


def fill_form(page, **fields: str) -> None:
    page.select_option("#f-family", fields.pop("family", "transport"))
    ids = {
        "bodies": "#f-bodies",
        "task_seed": "#f-task-seed",
        "k": "#f-k",
        "budget_s": "#f-budget",
        "seed": "#f-seed",
    }
    for name, value in fields.items():
        if name == "stop":
            page.select_option("#f-stop", value)
        else:
            page.fill(ids[name], value)


def viewer_frame(page, timeout_s: float = PATIENCE_S):
    """The embedded viewer's frame, once the iframe has navigated to it (it is in the page before that)."""
    deadline = time.monotonic() + timeout_s
    while not (frames := [f for f in page.frames if "/viewer/" in f.url]):
        assert time.monotonic() < deadline, "the viewer's frame never loaded"
        page.wait_for_timeout(100)
    return frames[0]


def not_blank(png: bytes) -> float:
    """Standard deviation of a screenshot's pixels: near 0 for an empty (one-colour) canvas."""
    import matplotlib.image

    return float(matplotlib.image.imread(io.BytesIO(png), format="png")[..., :3].std())


def wait_drawn(page, element, timeout_s: float = PATIENCE_S) -> None:
    """Until ``element``'s screenshot is more than one colour (the software rasterizer drew a frame)."""
    deadline = time.monotonic() + timeout_s
    while not_blank(element.screenshot()) <= 0.05:
        assert time.monotonic() < deadline, "the viewer drew nothing"
        page.wait_for_timeout(250)


def test_submit_watch_succeed_and_open_the_recording(server, page, artifacts) -> None:
    recordings: list[tuple[str, int]] = []
    page.on("response", lambda r: recordings.append((r.url, r.status)) if "recording" in r.url else None)
    open_index(page, server)
    page.evaluate("window.__sameDocument = true")  # gone if the page reloads
    fill_form(
        page, family="transport", bodies="2", task_seed="3", k="50", budget_s="60", stop="first", seed="0"
    )
    page.click("#f-submit")
    job_id = page.locator("#form-ok a").inner_text()
    row = page.locator(f'tr[data-job-id="{job_id}"]')
    expect()(row.locator("td.state .badge")).to_have_text("succeeded")
    expect()(row.locator("td.cost")).to_have_text("10")
    expect()(row.locator("td.task")).to_have_text("transport · 2 bodies · seed 3")
    assert page.evaluate("window.__sameDocument") is True  # the table updated itself
    spec = httpx.get(f"{server.url}/jobs/{job_id}").json()["spec"]
    assert spec == {
        "task": {"family": "transport", "bodies": 2, "seed": 3},
        "k": 50,
        "budget_s": 60.0,
        "stop": "first",
        "seed": 0,
        "in_flight": None,
        "max_skeletons": None,
        "directed": True,
        "optimistic_values": {},
    }
    page.screenshot(path=str(artifacts / "jobs.png"))

    row.locator("td.task").click()
    page.wait_for_url(f"**/ui/jobs/{job_id}")
    expect()(page.locator("#job-state .badge")).to_have_text("succeeded")
    steps = page.locator("#plan-steps tbody tr")
    expect()(steps).to_have_count(5)
    expect()(steps.nth(1).locator("td").nth(1)).to_have_text("pick")
    expect()(page.locator("#plan-meta")).to_contain_text("cost 10 · 5 actions")
    expect()(page.locator('[data-tile="skeletons_tried"]')).to_have_text("3 / 50")
    expect()(page.locator("#skeletons .steps li")).to_have_count(5)
    expect()(page.locator("#cancel")).to_be_hidden()

    # the embedded viewer: same-origin files, an absolute .rrd URL, the recording loaded, a canvas drawn
    frame_el = page.locator("#viewer-frame")
    expect()(frame_el).to_be_visible()
    src = frame_el.get_attribute("src")
    assert urlsplit(src).path == "/viewer/"
    assert parse_qs(urlsplit(src).query)["url"] == [f"{server.url}/viewer/recordings/{job_id}.rrd"]
    frame = viewer_frame(page)
    frame.wait_for_function("window._handle !== undefined")
    frame.wait_for_function(
        "(() => { try { return window._handle.save_recording().length > 1000 } "
        "catch (e) { return false } })()"
    )
    assert (f"{server.url}/jobs/{job_id}/recording", 200) in recordings
    expect()(frame.locator("canvas")).to_be_visible()
    wait_drawn(page, frame_el)
    page.screenshot(path=str(artifacts / "job.png"), full_page=True)
    assert page.errors == []


def test_invalid_form_shows_the_apis_messages_next_to_the_fields(server, page, artifacts) -> None:
    before = httpx.get(f"{server.url}/jobs").json()["total"]
    open_index(page, server)
    fill_form(page, family="transport", bodies="9", k="0")
    page.click("#f-submit")
    k_error = page.locator(".field:has(#f-k) .field-error")
    bodies_error = page.locator(".field:has(#f-bodies) .field-error")
    expect()(k_error).to_have_text("Input should be greater than or equal to 1, got 0")
    expect()(bodies_error).to_have_text("Input should be less than or equal to 6, got 9")
    expect()(page.locator("#f-k")).to_have_attribute("aria-invalid", "true")
    expect()(page.locator(".field:has(#f-budget) .field-error")).to_be_hidden()
    expect()(page.locator("#form-error")).to_be_hidden()
    page.screenshot(path=str(artifacts / "invalid-form.png"))
    assert httpx.get(f"{server.url}/jobs").json()["total"] == before  # nothing was queued

    page.fill("#f-k", "5")  # editing a field clears its message, not the others
    expect()(k_error).to_be_hidden()
    expect()(bodies_error).to_be_visible()
    # the only console error is the browser's own note of the 422 response
    assert [e for e in page.errors if "status of 422" not in e] == []


def test_live_progress_chart_then_cancel(server, page, artifacts) -> None:
    server.runner.hold_seeds.add(77)
    body = {"task": {"family": "cook", "bodies": 2, "seed": 1}, "seed": 77, "budget_s": 120}
    job_id = httpx.post(f"{server.url}/jobs", json=body).json()["id"]
    wait_state(server, job_id, {"running"})
    page.goto(f"{server.url}/ui/jobs/{job_id}")
    expect()(page.locator("#job-state .badge")).to_have_text("running")
    # progress arrives over server-sent events: the chart grows while the page stays open
    page.wait_for_function(
        "(document.querySelector('path[data-series=tree_nodes]')?.getAttribute('d') ?? '')"
        ".split('L').length > 5"
    )
    expect()(page.locator('[data-tile="phase"]')).to_have_text("search")
    first = int(page.locator('[data-tile="iterations"]').inner_text().replace(",", ""))
    page.wait_for_function(
        f"Number(document.querySelector('[data-tile=iterations]').textContent.replace(/,/g, '')) > {first}"
    )
    page.screenshot(path=str(artifacts / "running.png"), full_page=True)
    page.click("#cancel")
    expect()(page.locator("#job-state .badge")).to_have_text("cancelled")
    expect()(page.locator("#job-reason")).to_contain_text("cancelled by request")
    expect()(page.locator("#cancel")).to_be_hidden()
    assert httpx.get(f"{server.url}/jobs/{job_id}").json()["state"] == "cancelled"
    assert page.errors == []


def test_failed_job_shows_its_reason(server, page) -> None:
    body = {"task": {"family": "regrasp", "seed": 2}, "seed": 13}
    job_id = httpx.post(f"{server.url}/jobs", json=body).json()["id"]
    wait_state(server, job_id, {"failed"})
    page.goto(f"{server.url}/ui/jobs/{job_id}")
    expect()(page.locator("#job-reason")).to_contain_text(FAIL_REASON)
    expect()(page.locator("#plan")).to_contain_text("No plan: the job failed.")
    expect()(page.locator("#viewer")).to_contain_text("no recording")
    assert page.errors == []


def test_workers_panel_and_state_filter(server, page) -> None:
    job_id = httpx.post(f"{server.url}/jobs", json={"task": {"family": "transport"}, "seed": 13}).json()["id"]
    wait_state(server, job_id, {"failed"})
    open_index(page, server)
    expect()(page.locator("#workers-count")).to_have_text("2")
    expect()(page.locator(".worker-list li")).to_have_count(2)
    page.click('#state-filter .chip[data-state="failed"]')
    expect()(page.locator(f'tr[data-job-id="{job_id}"]')).to_be_visible()
    states = page.locator("#jobs-table tbody tr").evaluate_all("rows => rows.map(r => r.dataset.state)")
    assert states and set(states) == {"failed"}
    page.click('#state-filter .chip[data-state="cancelled"]')
    expect()(page.locator(f'tr[data-job-id="{job_id}"]')).to_have_count(0)
    assert page.errors == []


def test_an_unavailable_viewer_is_explained_on_the_job_page(page, tmp_path, monkeypatch) -> None:
    from dashboard.viewer.extract import ViewerUnavailable

    def no_binary() -> None:
        raise ViewerUnavailable("no `rerun` binary found; install the rerun-sdk wheel")

    monkeypatch.setattr("dashboard.viewer.cache.find_rerun_binary", no_binary)
    with serve(RecordingRunner(steps=2, step_s=0.01), tmp_path / "service", tmp_path / "no-viewer") as server:
        job_id = httpx.post(f"{server.url}/jobs", json={"task": {"family": "transport"}}).json()["id"]
        wait_state(server, job_id, {"succeeded"})
        page.goto(f"{server.url}/ui/jobs/{job_id}")
        expect()(page.locator("#viewer")).to_contain_text("The Rerun viewer is unavailable here.")
        expect()(page.locator("#viewer")).to_contain_text("install the rerun-sdk wheel")
        expect()(page.locator("#recording-download")).to_have_attribute("href", f"/jobs/{job_id}/recording")
        expect()(page.locator("#viewer-frame")).to_have_count(0)
        assert page.errors == []


def test_form_error_locations_and_chart_ticks(server, page) -> None:
    """The page's pure helpers, run in the browser: which field an API error names; axis ticks."""
    page.goto(server.url + "/ui/static/style.css")  # any same-origin page can import the modules
    result = page.evaluate(
        """async () => {
            const { fieldFor } = await import("/ui/static/js/form.js");
            const { ticks } = await import("/ui/static/js/chart.js");
            const families = new Set(["transport", "cook", "regrasp", "custom"]);
            return {
                bodies: fieldFor(["body", "task", "transport", "bodies"], families),
                taskSeed: fieldFor(["body", "task", "cook", "seed"], families),
                family: fieldFor(["body", "task"], families),
                k: fieldFor(["body", "k"], families),
                body: fieldFor(["body"], families),
                ticks: ticks(0, 0.93, 4),
                flat: ticks(5, 5, 4),
            };
        }"""
    )
    assert result["bodies"] == "task.bodies" and result["taskSeed"] == "task.seed"
    assert result["family"] == "task.family" and result["k"] == "k" and result["body"] is None
    assert result["ticks"] == [0, 0.2, 0.4, 0.6, 0.8]
    assert result["flat"][0] <= 5 <= result["flat"][-1]


def test_older_jobs_on_request(page, tmp_path) -> None:
    with serve(RecordingRunner(steps=1, step_s=0.001), tmp_path / "service", tmp_path / "unused") as server:
        with httpx.Client(base_url=server.url) as client:
            ids = [
                client.post("/jobs", json={"task": {"family": "regrasp", "seed": i}}).json()["id"]
                for i in range(53)
            ]
        open_index(page, server)
        rows = page.locator("#jobs-table tbody tr")
        expect()(rows).to_have_count(50)
        expect()(page.locator(f'tr[data-job-id="{ids[-1]}"]')).to_be_visible()  # newest first
        expect()(page.locator("#jobs-count")).to_have_text("newest 50 of 53")
        page.click("#jobs-more")
        expect()(rows).to_have_count(53)
        expect()(page.locator(f'tr[data-job-id="{ids[0]}"]')).to_be_attached()
        expect()(page.locator("#jobs-more")).to_be_hidden()
        expect()(page.locator("#jobs-count")).to_have_text("53")
        assert page.errors == []


def test_json_documents_are_checked_against_their_schema_in_the_page(server, page) -> None:
    """The form's checker (schema.js), run in the browser against the scene schema GET /tasks serves."""
    page.goto(server.url + "/ui/static/style.css")
    result = page.evaluate(
        """async () => {
            const { validate, pathText, parseJson } = await import("/ui/static/js/schema.js");
            const { locate } = await import("/ui/static/js/form.js");
            const schema = (await (await fetch("/tasks")).json()).scene_schema;
            const body = { name: "b1", size: [0.1, 0.1, 0.2], pose: [0.5, 0, 0.1, 0] };
            const ok = { family: "custom", bodies: [body], goal: [["On", "b1", "r"]] };
            const errs = (v) => validate(v, schema).map((e) => `${pathText(e.path)}: ${e.msg}`);
            const families = new Set(["transport", "custom"]);
            return {
                ok: errs(ok),
                missing: errs({ bodies: [] }),
                short: errs({ ...ok, bodies: [{ ...body, size: [0.1] }] }),
                wrongType: errs({ ...ok, bodies: [{ ...body, shape: "sphere", mass: -1 }] }),
                extra: errs({ ...ok, colour: 1 }),
                nullable: errs({ ...ok, camera: null }),
                camera: errs({ ...ok, camera: { fov_deg: 200 } }),
                json: parseJson('{"a": [1, 2,\\n  }').error,
                trailing: parseJson('{"a": 1} x').error,
                good: parseJson('{"a": [1, {"b": null}]}').value,
                scene: locate(["body", "task", "custom", "scene", "bodies", 0, "size"], families),
                preview: locate(["body", "task", "scene"], families),
            };
        }"""
    )
    assert result["ok"] == [] and result["nullable"] == []
    assert result["missing"] == ['family: missing: "family" is required', 'goal: missing: "goal" is required']
    assert result["short"] == ["bodies[0].size: expected at least 3 items, got 1"]
    assert 'bodies[0].shape: must be one of "box", "cylinder"' in result["wrongType"]
    assert "bodies[0].mass: must be > 0" in result["wrongType"]
    assert result["extra"] == ['colour: unknown field "colour"']
    assert result["camera"] == ["camera.fov_deg: must be < 180"]
    assert result["json"] == "line 2, column 3: expected a value, found '}'"
    assert result["trailing"] == "line 1, column 10: unexpected 'x' after the end of the document"
    assert result["good"] == {"a": [1, {"b": None}]}
    assert result["scene"] == {"key": "task.scene", "sub": ["bodies", 0, "size"]}
    assert result["preview"] == {"key": "task.scene", "sub": []}
