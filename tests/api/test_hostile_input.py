"""Hostile input the outside probe sent (issue 24): a bogus Last-Event-ID, /tasks/preview read by the same
strict JSON rule as POST /jobs, and PDDL nested deeper than the readers' limit. Each is a clear answer (the
stream with its end, a 422 naming the field), never a 500 or an empty 200."""

from __future__ import annotations

import pytest

from tests.api.package_support import package
from tests.api.server_support import submit, wait_state

STRICT = {"content-type": "application/json"}


@pytest.mark.parametrize(
    "last_event_id",
    ["1" * 25, str(2**63), "\u0661\u0662".encode(), "12abc", "-3"],
    ids=["25 digits", "2**63", "Arabic-Indic digits", "not a number", "negative"],
)
def test_a_bogus_last_event_id_gets_the_whole_stream_with_its_end(service, last_event_id):
    job_id = submit(service.client)
    wait_state(service.client, job_id, "succeeded")
    with service.client.stream(
        "GET", f"/jobs/{job_id}/events", headers={"Last-Event-ID": last_event_id}
    ) as resp:
        body = resp.read().decode()
    assert resp.status_code == 200
    assert "event: end" in body and '"state": "succeeded"' in body, body[:300]


def test_a_last_event_id_past_every_sample_still_ends_the_stream(service):
    job_id = submit(service.client)
    wait_state(service.client, job_id, "succeeded")
    with service.client.stream(
        "GET", f"/jobs/{job_id}/events", headers={"Last-Event-ID": str(2**63 - 1)}
    ) as resp:
        body = resp.read().decode()
    assert resp.status_code == 200 and "event: end" in body and "event: progress" not in body


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        ('{"family": "transport", "family": "cook"}', "body.family", ["twice"]),
        ('{"family": "transport", "seed": ' + "1" * 5000 + "}", "body.seed", ["5000 digits"]),
        ('{"family": "transport", "seed": NaN}', "body.seed", ["NaN"]),
    ],
    ids=["duplicate key", "5000-digit integer", "NaN"],
)
def test_the_preview_reads_json_as_strictly_as_jobs(service, text, field, words):
    resp = service.client.post("/tasks/preview", content=text.encode(), headers=STRICT)
    assert resp.status_code == 422, resp.text
    [error] = resp.json()["detail"]
    assert ".".join(str(p) for p in error["loc"]) == field
    assert all(w in error["msg"] for w in words), error["msg"]


def test_the_preview_of_deeply_nested_pddl_names_the_field_and_the_limit(service):
    task = package(goal="(and " * 600 + "(In a red)" + ")" * 600)["task"]
    resp = service.client.post("/tasks/preview", json=task)
    assert resp.status_code == 422, resp.text
    [error] = resp.json()["detail"]
    assert error["loc"] == ["body", "package", "problem"]
    assert "nested more than 64" in error["msg"] and "the limit is 64" in error["msg"]
