"""A domain package's plan file, written from plain data (domains.plan_json), is exactly what the reader's
model (domains.plan_file.PlanFile) builds and dumps from the same plan, and the model reads it unchanged:
the writer and the schema cannot drift apart."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from domains.plan_file import PlanAction, PlanFile
from domains.plan_json import jsonable, package_plan_json

PARAMS = {"move": ["?q1", "?q2"], "pick": ["?b", "?p", "?g"]}
ACTIONS: list[tuple[str, list[Any], list[str]]] = [
    ("move", [(0.0, 1.0), [2, 3.5]], ["q0", "#q1"]),
    ("pick", ["a", {"x": (1, (2, 3)), "y": None}, np.float64(0.25)], ["a", "pa", "#g1"]),
    ("move", [{1: "int key"}, [float("inf"), float("nan"), -0.0, 1e-5, 1e16, True]], ["#q1", "q0"]),
]
SCENE = {"family": "package", "package": "p", "problem": "(define)", "values": {"pa": (0.2, 1), "é": [1]}}


def _model(**fields: Any) -> PlanFile:
    """The plan file as the model builds it from the same plan (how it was written before)."""
    bound = []
    for name, values, names in ACTIONS:
        keys = [p.lstrip("?") for p in PARAMS[name]]
        bound.append(
            PlanAction(
                name=name, args=list(values), symbols=list(names), values=dict(zip(keys, values, strict=True))
            )
        )
    return PlanFile(
        status=fields.pop("status", "succeeded"), scene=dict(SCENE), robot_dof=0, actions=bound, **fields
    )


@pytest.mark.parametrize(
    "fields",
    [
        {},
        {"time_s": 1.25, "cost": 3, "skeleton": {"index": 0, "steps": [("a", 1)]}, "stats": {"n": (1, 2)}},
        {"status": "failed", "reason": "no plan", "cost": float("inf"), "stats": {"x": np.float64(2.0)}},
    ],
)
def test_the_plain_writer_writes_what_the_model_dumps(fields: dict[str, Any]) -> None:
    plain = package_plan_json(SCENE, PARAMS, ACTIONS, **dict(fields))
    model = _model(**dict(fields)).model_dump(mode="json")
    assert json.dumps(plain) == json.dumps(model)  # the same keys in the same order, the same values
    again = PlanFile.model_validate(plain).model_dump(mode="json")
    assert json.dumps(again) == json.dumps(plain)  # and the reader takes it as it is


def test_jsonable_is_pydantics_json_mode_of_any() -> None:
    from pydantic import TypeAdapter

    any_json = TypeAdapter(Any)
    values = [None, 1, True, "s", 0.5, float("inf"), float("nan"), (1, [2, (3,)]), {"a": {1: 2}}]
    for value in values:
        assert jsonable(value) == any_json.dump_python(value, mode="json")
    assert jsonable(np.float64(1.5)) == 1.5 and type(jsonable(np.float64(1.5))) is float
