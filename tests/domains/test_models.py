"""DomainModels: pure Python semantics (no pybullet)."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

from domains.registry import make_model, make_scene


def test_models_import_no_pybullet() -> None:
    code = (
        "import sys; from domains.registry import make_model, make_scene\n"
        "for f, n in [('transport', 2), ('cook', 2), ('regrasp', 1)]: "
        "make_model(make_scene(f, n)).initial_state()\n"
        "assert 'pybullet' not in sys.modules and 'ompl' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[2])


def test_transport_values_and_decisions() -> None:
    m = make_model(make_scene("transport", 2, seed=0))
    values = m.initial_values()
    assert set(values) == {"p_body1", "p_body2", "q0"} and len(values["q0"]) == 7
    assert m.decision_kind("sample-pose") == "continuous"
    assert m.decision_kind("sample-grasp") == "discrete"
    assert m.decision_kind("inverse-kinematics") is None
    choices = m.discrete_choices("sample-grasp", ["body1"], m.initial_state())
    assert [c[0]["name"] for c in choices] == ["top", "top1"]
    assert m.distance("sample-pose", [[0, 0, 0, 0]], [[0.3, 0.4, 0, 0]]) == 0.5


def test_regrasp_five_directions_and_cook_base_q0() -> None:
    r = make_model(make_scene("regrasp", seed=0))
    names = [
        c[0]["name"] for c in r.discrete_choices("sample-grasp-direction", ["body1", [0, 0, 0, 0]], None)
    ]
    assert names == ["top", "front", "back", "left", "right"]
    assert r.decision_kind("sample-place") == "continuous"
    c = make_model(make_scene("cook", 3, seed=0))
    assert len(c.initial_values()["q0"]) == 3 and len(c.initial_state()["robot"]) == 10


def test_apply_action_is_pure() -> None:
    m = make_model(make_scene("transport", 1, seed=0))
    s0 = m.initial_state()
    before = copy.deepcopy(s0)
    g = m.grasps("body1")[0]
    q = [0.1] * 7
    t = {"path": [q, [0.2] * 7, q], "grasp_index": 1}
    s1 = m.apply_action(s0, "move_free", [s0["robot"], q, {"path": [s0["robot"], q]}])
    s2 = m.apply_action(s1, "pick", ["body1", s0["bodies"]["body1"], g, q, t])
    assert s0 == before and s1["robot"] == q
    assert s2["held"]["body"] == "body1" and s1["held"] is None
    s3 = m.apply_action(s2, "place", ["body1", [0.4, -0.3, 0.04, 0.0], g, q, t])
    assert s3["held"] is None and s3["bodies"]["body1"] == [0.4, -0.3, 0.04, 0.0]
    assert s2["bodies"]["body1"] == s0["bodies"]["body1"]
    assert m.apply_action(s3, "clean", ["body1", "region2"]) == s3
