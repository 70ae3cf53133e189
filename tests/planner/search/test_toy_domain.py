"""The toy family's geometry and streams fail and succeed for the reasons they claim."""

from __future__ import annotations

import json

import pytest

from domains.toy.model import ToyModel, check_plan
from domains.toy.problem import make_world, pddl_texts
from domains.toy.streams import make_evaluate
from domains.toy.world import reach_failure
from services.planner.evaluation import EvalRequest


def test_tall_body_in_front_blocks_both_grasps_of_body1():
    world = make_world(2)
    state = world.initial_state()
    x1 = world.body("body1").x
    assert reach_failure(world, state, "body1", x1, "top") == "top grasp of body1 blocked by body2"
    assert reach_failure(world, state, "body1", x1, "side") == "side grasp of body1 blocked by body2"
    assert reach_failure(world, state, "body2", world.body("body2").x, "top") is None
    # body2 moved behind body1: body1 is free again
    state["poses"]["body2"] = 0.46
    assert reach_failure(world, state, "body1", x1, "top") is None


def test_far_end_of_region2_is_out_of_reach():
    world = make_world(1)
    assert "out of reach" in reach_failure(world, world.initial_state(), "body1", 1.15, "top")


def test_streams_are_seeded_by_the_request_alone():
    world = make_world(2)
    evaluate = make_evaluate(world)
    req = EvalRequest("sample-pose", ("body2", "region1"), world.initial_state(), seed=7, samples=5)
    a, b = evaluate(req), evaluate(req)
    assert a.ok and a.outputs == b.outputs and len(a.outputs) == 5
    assert all(0.03 <= o[0] <= 0.47 for o in a.outputs)
    other = evaluate(
        EvalRequest("sample-pose", ("body2", "region1"), world.initial_state(), seed=8, samples=5)
    )
    assert other.outputs != a.outputs


def test_ik_refuses_a_placement_that_overlaps_another_body():
    world = make_world(2)
    evaluate = make_evaluate(world)
    state = world.initial_state()
    res = evaluate(
        EvalRequest("inverse-kinematics", ("body2", world.body("body1").x + 0.03, "top"), state, 0)
    )
    assert not res.ok and res.reason == "body2 would overlap body1"


def test_holding_motion_over_a_tall_body_can_fail_but_free_motion_clears_short_ones():
    world = make_world(2)
    evaluate = make_evaluate(world)
    state = world.initial_state()
    state["poses"]["body1"] = None  # body1 is held
    outcomes = {
        evaluate(EvalRequest("plan-holding-motion", (-0.3, 0.9, "body1", "top"), state, s)).ok
        for s in range(60)
    }
    assert outcomes == {True, False}


def test_unknown_stream_is_a_failed_result_with_the_known_names():
    res = make_evaluate(make_world(1))(EvalRequest("teleport", (), {}, 0))
    assert not res.ok and "sample-pose" in res.reason


def test_check_plan_rejects_picking_a_blocked_body():
    world = make_world(2)
    x1 = world.body("body1").x
    actions = [
        ("move_free", (-0.3, x1, {"kind": "free", "path": [[-0.3, 0.2], [-0.3, 0.5], [x1, 0.5], [x1, 0.2]]})),
        ("pick", ("body1", x1, "top", x1, {})),
    ]
    problems = check_plan(world, actions)
    assert any("blocked by body2" in p for p in problems)
    assert any("goal not reached" in p for p in problems)


def test_model_applies_actions_without_touching_the_input_state():
    world = make_world(2)
    model = ToyModel(world)
    s0 = model.initial_state()
    s1 = model.apply_action(s0, "pick", ("body2", world.body("body2").x, "top", 0.0, {}))
    assert s0["poses"]["body2"] is not None and s0["holding"] is None
    assert s1["poses"]["body2"] is None and s1["holding"] == {"body": "body2", "grasp": "top"}
    assert (
        model.decision_kind("sample-pose") == "continuous" and model.decision_kind("plan-free-motion") is None
    )
    with pytest.raises(ValueError, match="unknown toy action"):
        model.apply_action(s0, "fly", ())


def test_pddl_texts_name_the_contract_vocabulary():
    domain, stream, problem = pddl_texts(make_world(2))
    for name in ("move_free", "move_holding", "pick", "place", ":action-costs"):
        assert name in domain
    for name in (
        "sample-pose",
        "sample-grasp",
        "inverse-kinematics",
        "plan-free-motion",
        "plan-holding-motion",
    ):
        assert f":stream {name}" in stream
    assert "(On body1 region2)" in problem and "p_body2" in problem
    with pytest.raises(ValueError, match="1 to 4 bodies"):
        make_world(9)


def test_scene_json_round_trips_and_the_backend_evaluates_against_it():
    from domains.toy.backend import ToyBackend
    from domains.toy.world import ToyWorld

    world = make_world(3, seed=5)
    assert ToyWorld.from_json(json.loads(json.dumps(world.to_json()))) == world
    backend = ToyBackend()
    built = backend.build_world(world.to_json())
    res = backend.evaluate(
        built,
        EvalRequest("inverse-kinematics", ("body1", world.body("body1").x, "top"), world.initial_state(), 0),
    )
    assert not res.ok and "blocked by" in res.reason
    with pytest.raises(ValueError, match="bad toy scene"):
        ToyWorld.from_json({"bodies": [{"name": "body1"}], "regions": []})
