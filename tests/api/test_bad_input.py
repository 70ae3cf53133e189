"""Bad input gets a 4xx with a message that names the problem, never a 500."""

from __future__ import annotations

import copy
import json

import pytest

from domains.registry import make_scene
from domains.scene import scene_to_json

TRANSPORT = {"family": "transport", "bodies": 2}
SCENE = {**scene_to_json(make_scene("transport", bodies=2, seed=1)), "family": "custom"}


def _scene(**fields):
    """A custom task whose scene passes the schema: only the service's limits refuse it."""
    scene = copy.deepcopy(SCENE)
    bodies = fields.pop("bodies", None)
    if bodies is not None:
        scene["bodies"] = [{**scene["bodies"][0], "name": f"b{i}"} for i in range(bodies)]
    return json.dumps({"task": {"family": "custom", "scene": {**scene, **fields}}}).encode()


def _body(**fields):
    return json.dumps({"task": TRANSPORT, **fields}).encode()


# (case, body bytes, expected status, a field location (dotted) that must be named, or None)
CASES = [
    ("k zero", _body(k=0), 422, "body.k"),
    ("k huge", _body(k=10**6), 422, "body.k"),
    ("k wrong type", _body(k="fifty"), 422, "body.k"),
    ("budget huge", _body(budget_s=1e9), 422, "body.budget_s"),
    ("budget zero", _body(budget_s=0), 422, "body.budget_s"),
    ("budget not a number", _body(budget_s="soon"), 422, "body.budget_s"),
    ("stop unknown", _body(stop="never"), 422, "body.stop"),
    ("seed negative", _body(seed=-1), 422, "body.seed"),
    ("seed a boolean", _body(seed=True), 422, "body.seed"),
    ("budget a boolean", _body(budget_s=False), 422, "body.budget_s"),
    (
        "task seed a boolean",
        json.dumps({"task": {"family": "transport", "seed": False}}).encode(),
        422,
        "body.task.transport.seed",
    ),
    ("unknown top-level field", _body(kk=3), 422, "body.kk"),
    (
        "bodies too many",
        json.dumps({"task": {"family": "transport", "bodies": 9}}).encode(),
        422,
        "body.task.transport.bodies",
    ),
    (
        "bodies zero",
        json.dumps({"task": {"family": "cook", "bodies": 0}}).encode(),
        422,
        "body.task.cook.bodies",
    ),
    (
        "bodies wrong type",
        json.dumps({"task": {"family": "transport", "bodies": "two"}}).encode(),
        422,
        "body.task.transport.bodies",
    ),
    (
        "bodies on regrasp",
        json.dumps({"task": {"family": "regrasp", "bodies": 2}}).encode(),
        422,
        "body.task.regrasp.bodies",
    ),
    ("unknown family", json.dumps({"task": {"family": "juggle"}}).encode(), 422, "body.task"),
    ("family missing", json.dumps({"task": {"bodies": 2}}).encode(), 422, "body.task"),
    ("task missing", json.dumps({"k": 5}).encode(), 422, "body.task"),
    ("task not an object", json.dumps({"task": "transport"}).encode(), 422, "body.task"),
    (
        "custom without scene",
        json.dumps({"task": {"family": "custom"}}).encode(),
        422,
        "body.task.custom.scene",
    ),
    (
        "custom scene not an object",
        json.dumps({"task": {"family": "custom", "scene": [1]}}).encode(),
        422,
        "body.task.custom.scene",
    ),
    (
        "custom scene with bodies missing their fields",
        json.dumps(
            {"task": {"family": "custom", "scene": {"bodies": [{"name": f"b{i}"} for i in range(100)]}}}
        ).encode(),
        422,
        "body.task.custom.scene.bodies.0.size",
    ),
    (
        "custom scene with an unknown field",
        json.dumps({"task": {"family": "custom", "scene": {**SCENE, "blob": "x" * 300_000}}}).encode(),
        422,
        "body.task.custom.scene.blob",
    ),
    (
        "custom scene of an unknown family",
        json.dumps({"task": {"family": "custom", "scene": {**SCENE, "family": "juggle"}}}).encode(),
        422,
        "body.task.custom.scene.family",
    ),
    ("custom scene with too many bodies", _scene(bodies=100), 422, "body.task.custom.scene.bodies"),
    ("custom scene too large", _scene(name="x" * 300_000), 422, "body.task.custom.scene"),
    ("malformed JSON", b'{"task": {"family": "transport",}', 422, "body"),
    ("truncated JSON", b'{"task": {"family"', 422, "body"),
    ("not UTF-8", b'{"task": "\xff\xfe"}', 422, "body"),
    ("empty body", b"", 422, "body"),
    ("JSON array", b"[1, 2]", 422, "body"),
    ("JSON null", b"null", 422, "body"),
    ("oversized body", _body(pad="x" * (2 * 1024 * 1024)), 413, None),
]


@pytest.mark.parametrize(("case", "body", "status", "field"), CASES, ids=[c[0] for c in CASES])
def test_bad_job_is_rejected_with_a_message(service, case, body, status, field):
    resp = service.client.post("/jobs", content=body, headers={"content-type": "application/json"})
    assert resp.status_code == status, resp.text
    payload = resp.json()
    if status == 422:
        locs = [".".join(str(p) for p in e["loc"]) for e in payload["detail"]]
        assert field in locs, f"{field} not named in {locs}"
        assert all(e["msg"] for e in payload["detail"])
        assert field.split(".")[-1] in payload["message"] or field == "body"
    else:
        assert "too large" in payload["detail"] and "limit" in payload["detail"]
    assert service.client.get("/jobs").json()["total"] == 0, "nothing was queued"


def test_malformed_json_says_where(service):
    resp = service.client.post("/jobs", content=b'{"k": 5,,}', headers={"content-type": "application/json"})
    assert resp.status_code == 422
    assert "malformed JSON at character 8" in resp.json()["message"]


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded", None])
def test_wrong_content_type_says_to_send_json(service, content_type):
    # what a cross-site form or fetch can send without a CORS preflight: refused before any parsing
    headers = {"content-type": content_type} if content_type else {}
    resp = service.client.post("/jobs", content=b'{"task": {"family": "transport"}}', headers=headers)
    assert resp.status_code == 415
    assert "Content-Type: application/json" in resp.json()["detail"]
    assert service.client.get("/jobs").json()["total"] == 0


def test_oversized_chunked_body_is_413(service):
    def chunks():
        for _ in range(40):
            yield b" " * 65536  # 2.5 MiB of JSON whitespace, no Content-Length

    resp = service.client.post("/jobs", content=chunks(), headers={"content-type": "application/json"})
    assert resp.status_code == 413
    assert "too large" in resp.json()["detail"]


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("GET", "/jobs/nosuchjob"),
        ("GET", "/jobs/nosuchjob/plan"),
        ("GET", "/jobs/nosuchjob/events"),
        ("GET", "/jobs/nosuchjob/recording"),
        ("POST", "/jobs/nosuchjob/cancel"),
    ],
)
def test_unknown_job_is_404(service, method, path):
    resp = service.client.request(method, path, json={} if method == "POST" else None)
    assert resp.status_code == 404
    assert resp.headers["content-type"] == "application/json"
    assert "no job with id 'nosuchjob'" in resp.json()["detail"]


@pytest.mark.parametrize(
    "params",
    [{"limit": 0}, {"limit": 10_000}, {"offset": -1}, {"limit": "ten"}, {"state": "done"}, {"cursor": "abc"}],
)
def test_bad_list_parameters_are_422(service, params):
    resp = service.client.get("/jobs", params=params)
    assert resp.status_code == 422
    assert resp.json()["detail"][0]["loc"][0] == "query"


def test_wrong_method_is_405_with_allow(service):
    resp = service.client.delete("/jobs")
    assert resp.status_code == 405
    assert set(resp.headers["allow"].split(", ")) == {"GET", "POST"}


def test_invalid_custom_scene_names_the_scene_field(service):
    resp = service.client.post("/jobs", json={"task": {"family": "custom", "scene": {"no_such_field": 1}}})
    assert resp.status_code == 422
    assert any(e["loc"][:4] == ["body", "task", "custom", "scene"] for e in resp.json()["detail"])
