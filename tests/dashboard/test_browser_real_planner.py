"""The dashboard in chromium with the real coordinator behind the API: a job planned by SymK, the PW-UCT
search and pybullet, watched to the end in the table, its plan on its page and its recording in the viewer."""

from __future__ import annotations

import httpx
import pytest

from services.coordinator.pipeline_runner import make_runner
from tests.dashboard.test_browser import expect, fill_form, open_index, viewer_frame, wait_drawn
from tests.validator.validate_support import assert_valid

pytestmark = [pytest.mark.browser, pytest.mark.timeout(400)]


@pytest.fixture(scope="module")
def runner():  # overrides the scripted runner of conftest.py
    real = make_runner(workers=0)  # streams evaluated in the service's own process
    yield real
    real.close()


def test_a_real_job_from_the_form_to_the_viewer(server, page, artifacts) -> None:
    open_index(page, server)
    fill_form(
        page, family="transport", bodies="2", task_seed="1", k="50", budget_s="60", stop="first", seed="0"
    )
    page.click("#f-submit")
    job_id = page.locator("#form-ok a").inner_text()
    row = page.locator(f'tr[data-job-id="{job_id}"]')
    expect()(row.locator("td.state .badge")).to_have_text("succeeded", timeout=180_000)
    job = httpx.get(f"{server.url}/jobs/{job_id}").json()
    plan = httpx.get(f"{server.url}/jobs/{job_id}/plan").json()
    assert next(a["args"][0] for a in plan["actions"] if a["name"] == "pick") == "body2"  # the blocker first
    assert_valid(plan)

    row.locator("td.task").click()
    page.wait_for_url(f"**/ui/jobs/{job_id}")
    expect()(page.locator("#job-state .badge")).to_have_text("succeeded")
    expect()(page.locator("#plan-steps tbody tr")).to_have_count(len(plan["actions"]))
    expect()(page.locator('[data-tile="tree_nodes"]')).to_have_text(f"{job['progress']['tree_nodes']:,}")
    frame_el = page.locator("#viewer-frame")
    expect()(frame_el).to_be_visible()
    frame = viewer_frame(page)
    frame.wait_for_function(
        "(() => { try { return window._handle.save_recording().length > 1000 } "
        "catch (e) { return false } })()"
    )
    expect()(frame.locator("canvas")).to_be_visible()
    wait_drawn(page, frame_el)
    page.screenshot(path=str(artifacts / "real-job.png"), full_page=True)
    assert page.errors == []
