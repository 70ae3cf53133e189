"""POST /tasks/preview: a task checked as a job would be, and its scene as a recording to look at first."""

from __future__ import annotations

import copy

from services.recording import read_recording


def test_a_family_task_and_a_custom_scene_preview_as_recordings(service, tmp_path) -> None:
    resp = service.client.post("/tasks/preview", json={"family": "transport", "bodies": 3, "seed": 2})
    assert resp.status_code == 200, resp.text
    preview = resp.json()
    assert preview["bodies"] == 3 and preview["url"].startswith("/tasks/previews/")
    rrd = service.client.get(preview["url"])
    assert rrd.status_code == 200 and rrd.headers["content-type"] == "application/octet-stream"
    path = tmp_path / "preview.rrd"
    path.write_bytes(rrd.content)
    content = read_recording(path)
    assert content.complete and content.recording_id.startswith("preview-")
    assert {
        "world/bodies/body1/geometry",
        "world/bodies/body3/geometry",
        "world/robot/panda_hand/visual_0",
    } <= content.entities
    # the same scene as a custom task: checked and previewed the same way; the same content, the same URL
    scene = {**preview["scene"], "family": "custom"}
    again = service.client.post("/tasks/preview", json={"family": "custom", "scene": scene}).json()
    assert again["bodies"] == 3
    assert (
        service.client.post("/tasks/preview", json={"family": "custom", "scene": scene}).json()["url"]
        == again["url"]
    )


def test_problems_name_their_field(service) -> None:
    scene = service.client.post(
        "/tasks/preview", json={"family": "transport", "bodies": 2, "seed": 0}
    ).json()["scene"]
    scene["family"] = "custom"
    short = copy.deepcopy(scene)
    short["bodies"][1]["size"] = [0.1, 0.1]  # a size needs three values
    resp = service.client.post("/tasks/preview", json={"family": "custom", "scene": short})
    assert resp.status_code == 422
    assert [e["loc"] for e in resp.json()["detail"]] == [["body", "custom", "scene", "bodies", 1, "size", 2]]
    floating = copy.deepcopy(scene)
    floating["bodies"][0]["pose"][2] += 0.3  # the planner's own check: it rests on nothing
    resp = service.client.post("/tasks/preview", json={"family": "custom", "scene": floating})
    assert resp.status_code == 422
    [problem] = resp.json()["detail"]
    assert problem["loc"] == [
        "body",
        "custom",
        "scene",
        "bodies",
        0,
        "pose",
    ]  # the field that is wrong (issue 17)
    assert "floats" in problem["msg"] and "body1" in problem["msg"]
    resp = service.client.post("/tasks/preview", json={"family": "transport", "bodies": 9})
    assert resp.status_code == 422 and resp.json()["detail"][0]["loc"] == ["body", "transport", "bodies"]
    assert service.client.get("/tasks/previews/0123456789abcdef.rrd").status_code == 404
    assert service.client.get("/tasks/previews/..%2F..%2Fjobs.rrd").status_code == 404
