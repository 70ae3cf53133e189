"""Every defect of a custom scene, and every value the strict JSON rule refuses, is a 422 at submission that
names the field and quotes the value sent; nothing is queued.
(The outside probes' cases, issues 17 and 24.)"""

from __future__ import annotations

import copy
import json
from typing import Any

import pytest

from domains.registry import make_scene
from domains.scene import scene_to_json
from tests.api.package_support import package

SCENE_LOC = "body.task.custom.scene"


def base_scene() -> dict[str, Any]:
    scene = scene_to_json(make_scene("transport", bodies=2, seed=1))
    return {**scene, "family": "custom"}


def custom(scene: dict[str, Any], **job: Any) -> dict[str, Any]:
    return {"task": {"family": "custom", "scene": scene}, "k": 5, "budget_s": 10, **job}


def edited(fn) -> dict[str, Any]:
    scene = copy.deepcopy(base_scene())
    fn(scene)
    return custom(scene)


def _set(path: list[Any], value: Any):
    def apply(scene: dict[str, Any]) -> None:
        target = scene
        for p in path[:-1]:
            target = target[p]
        target[path[-1]] = value

    return apply


def _overlap(scene: dict[str, Any]) -> None:
    scene["bodies"][1]["pose"] = list(scene["bodies"][0]["pose"])
    scene["bodies"][1]["size"] = list(scene["bodies"][0]["size"])


# (case, JSON body as text, the field that must be named, words the message must contain)
CASES: list[tuple[str, str, str, list[str]]] = [
    (
        "NaN coordinate",
        json.dumps(edited(_set(["bodies", 0, "pose", 0], float("nan")))),
        f"{SCENE_LOC}.bodies.0.pose.0",
        ["NaN"],
    ),
    (
        "Infinity coordinate",
        json.dumps(edited(_set(["bodies", 1, "pose", 1], float("inf")))),
        f"{SCENE_LOC}.bodies.1.pose.1",
        ["Infinity"],
    ),
    (
        "overlapping bodies",
        json.dumps(edited(_overlap)),
        f"{SCENE_LOC}.bodies.0.pose",
        ["overlap", "body1", "body2"],
    ),
    ("empty body list", json.dumps(edited(_set(["bodies"], []))), f"{SCENE_LOC}.bodies", ["no bodies"]),
    (
        "goal names an unknown object",
        json.dumps(edited(_set(["goal"], [["On", "body9", "region2"]]))),
        f"{SCENE_LOC}.goal.0.1",
        ["unknown object", "body9"],
    ),
    (
        "goal names an unknown predicate",
        json.dumps(edited(_set(["goal"], [["Onn", "body1", "region2"]]))),
        f"{SCENE_LOC}.goal.0.0",
        ["predicate", "onn"],
    ),
    (
        "goal atom with the wrong arity",
        json.dumps(edited(_set(["goal"], [["On", "body1"]]))),
        f"{SCENE_LOC}.goal.0.0",
        ["expects 2 arguments", "got 1"],
    ),
    ("empty goal", json.dumps(edited(_set(["goal"], []))), f"{SCENE_LOC}.goal", ["goal is empty"]),
    (
        "region on an unknown surface",
        json.dumps(edited(_set(["regions", 1, "surface"], "shelf9"))),
        f"{SCENE_LOC}.regions.1.surface",
        ["unknown surface", "shelf9"],
    ),
    (
        "upper-case body name",
        json.dumps(edited(_set(["bodies", 0, "name"], "Body1"))),
        f"{SCENE_LOC}.bodies.0.name",
        ["Body1", "lower-case"],
    ),
    (
        "body name starting with a digit",
        json.dumps(edited(_set(["bodies", 1, "name"], "2nd"))),
        f"{SCENE_LOC}.bodies.1.name",
        ["2nd"],
    ),
    (
        "body name with a space",
        json.dumps(edited(_set(["bodies", 1, "name"], "body 2"))),
        f"{SCENE_LOC}.bodies.1.name",
        ["body 2"],
    ),
    (
        "coordinate 1e308",
        json.dumps(edited(_set(["bodies", 0, "pose", 0], 1e308))),
        f"{SCENE_LOC}.bodies.0.pose.0",
        ["1e+308", "out of range"],
    ),
    (
        "a boolean for a coordinate",
        json.dumps(edited(_set(["bodies", 0, "pose", 3], True))),
        f"{SCENE_LOC}.bodies.0.pose.3",
        ["valid number", "true"],
    ),
    (
        "a string for a coordinate",
        json.dumps(edited(_set(["bodies", 0, "size", 2], "0.08"))),
        f"{SCENE_LOC}.bodies.0.size.2",
        ["valid number", '"0.08"'],
    ),
    (
        "a string for budget_s",
        json.dumps(custom(base_scene(), budget_s="20")),
        "body.budget_s",
        ["valid number", '"20"'],
    ),
    (
        "a string for k",
        json.dumps({"task": {"family": "transport"}, "k": "5"}),
        "body.k",
        ["valid integer", '"5"'],
    ),
    (
        "a float for bodies",
        json.dumps({"task": {"family": "transport", "bodies": 2.0}}),
        "body.task.transport.bodies",
        ["valid integer", "2.0"],
    ),
    ("a boolean for k", json.dumps({"task": {"family": "transport"}, "k": True}), "body.k", ["true"]),
    ("NaN budget", '{"task": {"family": "transport"}, "budget_s": NaN}', "body.budget_s", ["NaN", "finite"]),
    ("-Infinity seed", '{"task": {"family": "transport"}, "seed": -Infinity}', "body.seed", ["Infinity"]),
    (
        "1e400",
        '{"task": {"family": "transport"}, "budget_s": 1e400}',
        "body.budget_s",
        ["1e400", "too large"],
    ),
    (
        "5000-digit integer",
        '{"task": {"family": "transport"}, "k": ' + "9" * 5000 + "}",
        "body.k",
        ["5000 digits"],
    ),
    (
        "deep nesting",
        '{"task": {"family": "transport"}, "x": ' + "[" * 3000 + "]" * 3000 + "}",
        "body",
        ["nested too deeply"],
    ),
    ("duplicate key", '{"task": {"family": "transport"}, "k": 5, "k": 6}', "body.k", ["twice"]),
    (
        "a region of negative size",
        json.dumps(edited(_set(["regions", 1, "size"], [-0.1, 0.2]))),
        f"{SCENE_LOC}.regions.1.size",
        ["must be positive", "-0.1"],
    ),
    (
        "a surface of zero thickness",
        json.dumps(edited(_set(["surfaces", 0, "size", 2], 0.0))),
        f"{SCENE_LOC}.surfaces.0.size",
        ["must be positive"],
    ),
    (
        "a string for a pose of a package problem",
        json.dumps(package(pa="abc")),
        "body.task.package.values.pa",
        ["'inverse-kinematics'", "'pose'", "float", "valid number", '"abc"'],
    ),
    (
        "null for a region of a package problem",
        json.dumps(package(red=None)),
        "body.task.package.values.red",
        ["'region'", "tuple[float, float]", "null"],
    ),
    (
        "a PDDL goal of 600 nested (and",
        json.dumps(package(goal="(and " * 600 + "(In a red)" + ")" * 600)),
        "body.task.package.problem",
        ["nested more than 64", "the limit is 64", "problem.pddl:9"],
    ),
    (
        "a problem of 20,000 extra objects",
        json.dumps(package(objects=20_000)),
        "body.task.package.problem",
        ["20007 objects", "at most 5000"],
    ),
]


@pytest.mark.parametrize(("case", "text", "field", "words"), CASES, ids=[c[0] for c in CASES])
def test_defect_is_422_naming_field_and_value(service, case, text, field, words):
    resp = service.client.post("/jobs", content=text.encode(), headers={"content-type": "application/json"})
    assert resp.status_code == 422, resp.text
    payload = resp.json()
    locs = [".".join(str(p) for p in e["loc"]) for e in payload["detail"]]
    assert field in locs, f"{field} not named in {locs}: {payload['message']}"
    message = next(e["msg"] for e, loc in zip(payload["detail"], locs, strict=True) if loc == field)
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    assert "less than or equal" not in message and "UTF-8" not in message, message
    assert service.client.get("/jobs").json()["total"] == 0, "nothing was queued"


def test_a_valid_custom_scene_is_accepted_and_runs(service):
    resp = service.client.post("/jobs", json=custom(base_scene()))
    assert resp.status_code == 202, resp.text


def test_the_package_problem_within_the_limits_is_accepted(service):
    deep = "(and " * 55 + "(In a red)" + ")" * 55  # 55 + define + :goal + the atom: under 64 levels
    for job in (package(), package(goal=deep), package(objects=4000), package(pa=0.25)):
        resp = service.client.post("/jobs", json=job)
        assert resp.status_code == 202, resp.text


def test_the_strict_rule_accepts_integers_for_floats(service):
    # 20 (an integer) is a fine budget; only strings and booleans are refused
    assert (
        service.client.post("/jobs", json={"task": {"family": "transport"}, "budget_s": 20}).status_code
        == 202
    )
