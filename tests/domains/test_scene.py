"""Scene descriptions: generators, validation messages, JSON schema (pure Python, no pybullet)."""

from __future__ import annotations

import json

import pytest

from domains.registry import make_model, make_scene, scene_from_task
from domains.scene import SceneError, parse_scene, scene_json_schema, scene_to_json, supported_in


def _custom(**over) -> dict:
    scene = {
        "family": "custom",
        "bodies": [{"name": "body1", "size": [0.05, 0.05, 0.1], "pose": [0.5, 0.0, 0.05, 0.0]}],
        "surfaces": [{"name": "slab", "size": [0.4, 0.4, 0.02], "pose": [0.5, 0.0, -0.01, 0.0]}],
        "regions": [{"name": "region1", "surface": "slab", "center": [0.5, 0.0], "size": [0.4, 0.4]}],
        "goal": [["On", "body1", "region1"]],
    }
    scene.update(over)
    return scene


@pytest.mark.parametrize(
    ("family", "bodies"), [("transport", 1), ("transport", 4), ("cook", 1), ("cook", 6), ("regrasp", 1)]
)
def test_generated_scenes_are_valid_and_seeded(family: str, bodies: int) -> None:
    a = make_scene(family, bodies, seed=5)
    assert len(a.bodies) == bodies
    assert scene_to_json(a) == scene_to_json(make_scene(family, bodies, seed=5))
    assert scene_to_json(a) != scene_to_json(make_scene(family, bodies, seed=6))
    parse_scene(json.dumps(scene_to_json(a)))  # round trip through JSON text
    assert a.bodies[0].name == "body1"


def test_initial_bodies_rest_on_their_start_region() -> None:
    s = make_scene("transport", 3, seed=1)
    assert all(supported_in(s, b.name, b.pose, "region1") for b in s.bodies)
    c = make_scene("cook", 4, seed=2)
    assert all(supported_in(c, b.name, b.pose, "table") for b in c.bodies)
    r = make_scene("regrasp", seed=3)
    assert supported_in(r, "body1", r.body("body1").pose, "drawer")


def test_custom_scene_accepted() -> None:
    scene = scene_from_task({"family": "custom", "scene": _custom()})
    assert scene.family == "custom"
    assert make_model(scene).initial_values()["p_body1"] == [0.5, 0.0, 0.05, 0.0]


def test_overlapping_bodies_rejected() -> None:
    bodies = [
        {"name": "body1", "size": [0.05, 0.05, 0.1], "pose": [0.5, 0.0, 0.05, 0.0]},
        {"name": "body2", "size": [0.05, 0.05, 0.1], "pose": [0.52, 0.01, 0.05, 0.0]},
    ]
    with pytest.raises(SceneError, match="'body1' and 'body2' overlap"):
        parse_scene(_custom(bodies=bodies))


def test_unknown_robot_rejected() -> None:
    with pytest.raises(SceneError, match="unknown robot 'pr2'; use one of panda, mobile_panda"):
        parse_scene(_custom(robot={"kind": "pr2"}))


def test_unreachable_region_rejected() -> None:
    far = _custom(
        bodies=[{"name": "body1", "size": [0.05, 0.05, 0.1], "pose": [2.0, 0.0, 0.05, 0.0]}],
        surfaces=[{"name": "slab", "size": [0.4, 0.4, 0.02], "pose": [2.0, 0.0, -0.01, 0.0]}],
        regions=[{"name": "region1", "surface": "slab", "center": [2.0, 0.0], "size": [0.4, 0.4]}],
    )
    with pytest.raises(SceneError, match=r"region .region1. is out of reach: .* move it closer"):
        parse_scene(far)


def test_floating_body_rejected() -> None:
    with pytest.raises(SceneError, match="body 'body1' floats"):
        parse_scene(
            _custom(bodies=[{"name": "body1", "size": [0.05, 0.05, 0.1], "pose": [0.5, 0.0, 0.3, 0.0]}])
        )


def test_bad_fields_named() -> None:
    with pytest.raises(SceneError, match=r"bodies\.0\.size: .*positive"):
        parse_scene(
            _custom(bodies=[{"name": "body1", "size": [0.05, -1, 0.1], "pose": [0.5, 0.0, 0.05, 0.0]}])
        )
    with pytest.raises(SceneError, match="unknown object 'body9'"):
        parse_scene(_custom(goal=[["On", "body9", "region1"]]))
    with pytest.raises(SceneError, match="unknown surface 'nowhere'"):
        parse_scene(_custom(regions=[{"name": "r", "surface": "nowhere", "center": [0, 0], "size": [1, 1]}]))
    with pytest.raises(SceneError, match="takes 1-6 bodies"):
        make_scene("transport", 7)


def test_json_schema_exported() -> None:
    schema = scene_json_schema()
    assert {"bodies", "goal", "family"} <= set(schema["required"])
    assert "Body" in schema["$defs"]
    json.dumps(schema)


def test_many_seeds_generate_valid_scenes() -> None:
    for seed in range(60):
        for bodies in (1, 2, 3, 4):
            make_scene("transport", bodies, seed)
        make_scene("cook", 1 + seed % 6, seed)
        make_scene("regrasp", 1, seed)


def test_yawed_neighbours_are_not_false_overlaps() -> None:
    # two boxes 7 cm apart along a diagonal: their axis-aligned bounding boxes overlap, the boxes do not
    bodies = [
        {"name": "body1", "size": [0.05, 0.05, 0.1], "pose": [0.5, 0.0, 0.05, 0.7]},
        {"name": "body2", "size": [0.05, 0.05, 0.1], "pose": [0.55, 0.05, 0.05, 0.0]},
    ]
    parse_scene(_custom(bodies=bodies))


def test_job_spec_tasks_become_scenes() -> None:
    from services.coordinator.spec import JobSpec

    for task, n in [
        ({"family": "transport", "bodies": 3, "seed": 2}, 3),
        ({"family": "cook", "bodies": 6}, 6),
        ({"family": "regrasp"}, 1),
    ]:
        scene = scene_from_task(JobSpec(task=task).task)
        assert scene.family == task["family"] and len(scene.bodies) == n
