"""``EvalRequest.verify`` on the worker: an earlier output re-checked in another state, for every pybullet
stream, directly and through the actions of a real plan."""

from __future__ import annotations

import copy

import pytest

from domains.panda import HOME
from domains.plan_file import ACTION_PARAMS
from domains.pybullet.backend import PybulletBackend
from domains.registry import make_model, make_scene
from domains.scene import scene_to_json
from services.planner.evaluation import EvalRequest, EvalResult
from tests.validator.mutation_support import fixture

BACKEND = PybulletBackend()
AWAY = [0.45, -0.35, 0.11, 0.0]  # body2 moved onto region2, out of body1's way


class Env:
    def __init__(self, family: str, bodies: int, seed: int = 0):
        self.scene = make_scene(family, bodies, seed)
        self.world = BACKEND.build_world(scene_to_json(self.scene))
        self.model = make_model(self.scene)
        self.state = self.model.initial_state()

    def ev(self, stream: str, *inputs, state=None, seed: int = 1, verify=None) -> EvalResult:
        req = EvalRequest(
            stream, tuple(inputs), state or self.state, seed, 1, None if verify is None else tuple(verify)
        )
        return BACKEND.evaluate(self.world, req)

    def moved(self, body: str, pose: list[float]) -> dict:
        state = copy.deepcopy(self.state)
        state["bodies"][body] = list(pose)
        return state


@pytest.fixture(scope="module")
def t2() -> Env:
    return Env("transport", 2)


def test_ik_verified_where_it_was_found_and_blocked_where_the_blocker_stands(t2: Env) -> None:
    free = t2.moved("body2", AWAY)
    p1 = t2.state["bodies"]["body1"]
    g = next(
        g for g in t2.model.grasps("body1") if t2.ev("inverse-kinematics", "body1", p1, g, state=free).ok
    )
    out = t2.ev("inverse-kinematics", "body1", p1, g, state=free).outputs[0]
    again = t2.ev("inverse-kinematics", "body1", p1, g, state=free, verify=out)
    assert again.ok and again.outputs == [out]
    blocked = t2.ev("inverse-kinematics", "body1", p1, g, verify=out)  # body2 back next to body1
    assert not blocked.ok and blocked.blockers == ["body2"], blocked
    assert "body2" in blocked.reason and "reused path" in blocked.reason


def test_free_motion_verified_and_blocked(t2: Env) -> None:
    free = t2.moved("body2", AWAY)
    p1 = t2.state["bodies"]["body1"]
    g = next(
        g for g in t2.model.grasps("body1") if t2.ev("inverse-kinematics", "body1", p1, g, state=free).ok
    )
    _, t = t2.ev("inverse-kinematics", "body1", p1, g, state=free).outputs[0]
    q = t["path"][t["grasp_index"]]  # the hand down at body1, where body2 stood
    motion = t2.ev("plan-free-motion", list(HOME), q, state=free)
    assert motion.ok
    assert t2.ev("plan-free-motion", list(HOME), q, state=free, verify=motion.outputs[0]).ok
    blocked = t2.ev("plan-free-motion", list(HOME), q, verify=motion.outputs[0])
    assert not blocked.ok and blocked.blockers == ["body2"], blocked


def test_holding_motion_verified_with_the_body_in_the_hand() -> None:
    one = Env("transport", 1)
    p1 = one.state["bodies"]["body1"]
    g = one.model.grasps("body1")[0]
    q, t = one.ev("inverse-kinematics", "body1", p1, g).outputs[0]
    held = one.model.apply_action(one.state, "pick", ["body1", p1, g, q, t])
    (pose,) = one.ev("sample-pose", "body1", "region2").outputs[0]
    q2, _ = one.ev("inverse-kinematics", "body1", pose, g, state=held).outputs[0]
    motion = one.ev("plan-holding-motion", q, q2, "body1", g, state=held)
    assert motion.ok
    assert one.ev("plan-holding-motion", q, q2, "body1", g, state=held, verify=motion.outputs[0]).ok
    # the body held 13 cm lower in the hand goes through the slab at the end: the reused path fails
    deep = copy.deepcopy(g)
    deep["tf"][2] += 0.13
    held_deep = copy.deepcopy(held)
    held_deep["held"]["grasp"] = deep
    res = one.ev("plan-holding-motion", q, q2, "body1", deep, state=held_deep, verify=motion.outputs[0])
    assert not res.ok and "collides" in res.reason


def test_placement_verified_and_overlapped(t2: Env) -> None:
    res = t2.ev("sample-pose", "body2", "region2")
    (pose,) = res.outputs[0]
    assert t2.ev("sample-pose", "body2", "region2", verify=res.outputs[0]).ok
    crowded = t2.moved("body1", [pose[0], pose[1], 0.04, 0.0])  # body1 stands there now
    bad = t2.ev("sample-pose", "body2", "region2", state=crowded, verify=res.outputs[0])
    assert not bad.ok and bad.blockers == ["body1"], bad


def test_grasps_always_verify_and_unknown_streams_say_so(t2: Env) -> None:
    g = t2.model.grasps("body1")[0]
    assert t2.ev("sample-grasp", "body1", verify=[g]).outputs == [[g]]
    assert "unknown stream" in t2.ev("fly", "body1", verify=[1]).reason


def test_visibility_verified_and_refused() -> None:
    rg = Env("regrasp", 1)
    p = rg.state["bodies"]["body1"]
    assert rg.ev("test-visible", "body1", p, "camera", verify=[]).ok
    (shelf,) = rg.ev("sample-place", "body1", "shelf").outputs[0]
    res = rg.ev("test-visible", "body1", shelf, "camera", verify=[])
    assert not res.ok and "not visible" in res.reason


def test_base_motion_verified() -> None:
    ck = Env("cook", 1)
    p1 = ck.state["bodies"]["body1"]
    res = next(r for g in ck.model.grasps("body1") if (r := ck.ev("inverse-kinematics", "body1", p1, g)).ok)
    bq, _ = res.outputs[0]
    q0 = ck.model.initial_values()["q0"]
    move = ck.ev("plan-base-motion", q0, bq)
    assert move.ok and ck.ev("plan-base-motion", q0, bq, verify=move.outputs[0]).ok


def test_every_trajectory_of_a_real_plan_verifies_in_the_state_it_is_used() -> None:
    """Replaying transport-3's plan file: each action's trajectory, re-checked by its stream in the state
    before the action, holds; body1's pick re-checked in the initial state (blockers in place) does not."""
    plan = fixture("transport3.json")
    scene = make_scene("transport", 3, 0)
    world = BACKEND.build_world(scene_to_json(scene))
    model = make_model(scene)
    state = model.initial_state()
    streams = {"move_free": "plan-free-motion", "move_holding": "plan-holding-motion"}
    checked = 0
    for act in plan["actions"]:
        v = act["values"]
        if act["name"] in ("pick", "place"):
            req = EvalRequest("inverse-kinematics", (v["b"], v["p"], v["g"]), state, 0, 1, (v["q"], v["t"]))
        else:
            inputs = (v["q1"], v["q2"]) + ((v["b"], v["g"]) if act["name"] == "move_holding" else ())
            req = EvalRequest(streams[act["name"]], inputs, state, 0, 1, (v["t"],))
        res = BACKEND.evaluate(world, req)
        assert res.ok, (act["name"], act["args"], res.reason)
        checked += 1
        state = model.apply_action(state, act["name"], [v[k] for k in ACTION_PARAMS[act["name"]]])
    assert checked == len(plan["actions"])
    pick1 = next(a for a in plan["actions"] if a["name"] == "pick" and a["values"]["b"] == "body1")
    v = pick1["values"]
    early = BACKEND.evaluate(
        world,
        EvalRequest(
            "inverse-kinematics", (v["b"], v["p"], v["g"]), model.initial_state(), 0, 1, (v["q"], v["t"])
        ),
    )
    assert not early.ok and set(early.blockers) <= {"body2", "body3"} and early.blockers, early
    world.close()
