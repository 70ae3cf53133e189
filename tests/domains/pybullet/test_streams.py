"""Every stream on every family with real pybullet + OMPL: works, and fails for geometric reasons."""

from __future__ import annotations

import numpy as np
import pytest

from domains.grasps import hand_pose
from domains.panda import HOME
from domains.pybullet.backend import PybulletBackend
from domains.pybullet.ik import solve_ik
from domains.registry import make_model, make_scene
from domains.scene import SceneError, scene_to_json, supported_in
from services.planner.evaluation import EvalRequest

BACKEND = PybulletBackend()


class Fam:
    def __init__(self, family: str, bodies: int, seed: int = 0):
        self.scene = make_scene(family, bodies, seed)
        self.world = BACKEND.build_world(scene_to_json(self.scene))
        self.model = make_model(self.scene)
        self.state = self.model.initial_state()

    def ev(self, stream: str, *inputs, state=None, seed: int = 1, samples: int = 1):
        return BACKEND.evaluate(
            self.world, EvalRequest(stream, tuple(inputs), state or self.state, seed, samples)
        )


@pytest.fixture(scope="module")
def t2() -> Fam:
    return Fam("transport", 2)


@pytest.fixture(scope="module")
def rg() -> Fam:
    return Fam("regrasp", 1)


@pytest.fixture(scope="module")
def ck() -> Fam:
    return Fam("cook", 2)


def _moved(f: Fam, body: str, pose) -> dict:
    state = f.model.initial_state()
    state["bodies"][body] = list(pose)
    return state


def test_sample_pose_candidates_are_stable_and_free(t2: Fam) -> None:
    res = t2.ev("sample-pose", "body2", "region2", samples=5)
    assert res.ok and len(res.outputs) == 5
    for (pose,) in res.outputs:
        assert supported_in(t2.scene, "body2", pose, "region2")
    # region1 has the bodies in it: candidates avoid them
    res = t2.ev("sample-pose", "body2", "region1", samples=20)
    b1 = t2.state["bodies"]["body1"]
    for (pose,) in res.outputs:
        assert max(abs(pose[0] - b1[0]), abs(pose[1] - b1[1])) > 0.05


def test_sample_pose_fails_when_region_is_full() -> None:
    # a custom scene: a 14 cm square region holding five 4.5 cm bodies in an X; a sixth cannot fit
    cells = [(0.0, 0.0), (0.045, 0.045), (0.045, -0.045), (-0.045, 0.045), (-0.045, -0.045)]
    bodies = [{"name": "body1", "size": [0.045, 0.045, 0.07], "pose": [0.3, -0.4, 0.035, 0.0]}]
    bodies += [
        {"name": f"body{i + 2}", "size": [0.045, 0.045, 0.07], "pose": [0.5 + x, y, 0.035, 0.0]}
        for i, (x, y) in enumerate(cells)
    ]
    scene = {
        "family": "custom",
        "bodies": bodies,
        "surfaces": [
            {"name": "slab", "size": [0.14, 0.14, 0.02], "pose": [0.5, 0.0, -0.01, 0.0]},
            {"name": "side", "size": [0.2, 0.2, 0.02], "pose": [0.3, -0.4, -0.01, 0.0]},
        ],
        "regions": [
            {"name": "tight", "surface": "slab", "center": [0.5, 0.0], "size": [0.14, 0.14]},
            {"name": "free", "surface": "side", "center": [0.3, -0.4], "size": [0.2, 0.2]},
        ],
        "goal": [["On", "body1", "tight"]],
    }
    world = BACKEND.build_world(scene)
    state = make_model(scene).initial_state()
    res = BACKEND.evaluate(world, EvalRequest("sample-pose", ("body1", "tight"), state, 1, 1))
    assert not res.ok and "no collision-free placement of body1 in tight" in res.reason
    state["bodies"].pop("body2")  # empty the centre cell: now it fits
    state["bodies"]["body2"] = [0.3, -0.35, 0.035, 0.0]
    assert BACKEND.evaluate(world, EvalRequest("sample-pose", ("body1", "tight"), state, 1, 1)).ok
    assert not BACKEND.evaluate(world, EvalRequest("sample-pose", ("body1", "nowhere"), state, 1, 1)).ok
    BACKEND.close_world(world)


def test_sample_grasp_lists_discrete_choices(t2: Fam, rg: Fam) -> None:
    res = t2.ev("sample-grasp", "body1", samples=5)
    assert sorted(o[0]["name"] for o in res.outputs) == ["top", "top1"]
    res = rg.ev("sample-grasp-direction", "body1", rg.state["bodies"]["body1"], samples=5)
    assert sorted(o[0]["name"] for o in res.outputs) == sorted(["top", "front", "back", "left", "right"])


def test_transport2_top_grasp_blocked_until_body2_moves(t2: Fam) -> None:
    p1 = t2.state["bodies"]["body1"]
    for g in t2.model.grasps("body1"):
        res = t2.ev("inverse-kinematics", "body1", p1, g)
        assert not res.ok and "inverse-kinematics(body1)" in res.reason
    moved = _moved(t2, "body2", [0.45, -0.35, 0.11, 0.0])
    res = [t2.ev("inverse-kinematics", "body1", p1, g, state=moved) for g in t2.model.grasps("body1")]
    assert any(r.ok for r in res)
    q, t = next(r for r in res if r.ok).outputs[0]
    assert len(q) == 7 and t["path"][0] == q and t["path"][-1] == q
    assert 0 < t["grasp_index"] < len(t["path"]) - 1


def test_blocker_itself_is_graspable(t2: Fam) -> None:
    p2 = t2.state["bodies"]["body2"]
    assert any(t2.ev("inverse-kinematics", "body2", p2, g).ok for g in t2.model.grasps("body2"))


def test_free_motion_plans_and_fails_into_obstacles(t2: Fam) -> None:
    moved = _moved(t2, "body2", [0.45, -0.35, 0.11, 0.0])
    g = t2.model.grasps("body1")[0]
    q, t = t2.ev("inverse-kinematics", "body1", t2.state["bodies"]["body1"], g, state=moved).outputs[0]
    res = t2.ev("plan-free-motion", list(HOME), q, state=moved)
    assert res.ok and res.outputs[0][0]["path"][0] == list(HOME) and res.outputs[0][0]["path"][-1] == q
    assert res.cost > 0
    # with body2 back where it stood, the grasp configuration is in collision
    res = t2.ev("plan-free-motion", list(HOME), t["path"][t["grasp_index"]])
    assert not res.ok and "goal configuration in collision" in res.reason


def test_holding_motion_checks_the_held_body(t2: Fam) -> None:
    one = Fam("transport", 1)
    p1 = one.state["bodies"]["body1"]
    g = one.model.grasps("body1")[0]
    q, t = one.ev("inverse-kinematics", "body1", p1, g).outputs[0]
    held = one.model.apply_action(one.state, "pick", ["body1", p1, g, q, t])
    (pose,) = one.ev("sample-pose", "body1", "region2").outputs[0]
    q2, _ = one.ev("inverse-kinematics", "body1", pose, g, state=held).outputs[0]
    res = one.ev("plan-holding-motion", q, q2, "body1", g, state=held)
    assert res.ok
    # 2 cm below the grasp: the empty hand is still clear of the slab, the held body is in it
    pos, quat = hand_pose(p1, g)
    one.world.set_state(one.state)
    low, why = solve_ik(
        one.world,
        (pos[0], pos[1], pos[2] - 0.02),
        quat,
        np.random.default_rng(0),
        t["path"][1],
        collision=lambda q: None,
    )
    assert low is not None, why
    away = _moved(one, "body1", pose)  # hand empty, body1 elsewhere: the low configuration is free
    assert one.ev("plan-free-motion", q, low, state=away).ok
    res = one.ev("plan-holding-motion", q, low, "body1", g, state=held)
    assert not res.ok and "goal configuration in collision" in res.reason


def test_regrasp_grasps_where_the_paper_says(rg: Fam) -> None:
    p = rg.state["bodies"]["body1"]
    ok = {g["name"] for g in rg.model.grasps("body1") if rg.ev("inverse-kinematics", "body1", p, g).ok}
    assert ok == {"top"}  # in the drawer, between the blocks
    shelf = [o[0] for o in rg.ev("sample-place", "body1", "shelf", samples=6).outputs]
    for pose in shelf:
        assert not rg.ev("inverse-kinematics", "body1", pose, rg.model.grasps("body1")[0]).ok  # top: ceiling
    assert any(
        rg.ev("inverse-kinematics", "body1", pose, g).ok
        for pose in shelf
        for g in rg.model.grasps("body1")[1:]
    )


def test_test_visible(rg: Fam) -> None:
    p = rg.state["bodies"]["body1"]
    assert rg.ev("test-visible", "body1", p, "camera").ok
    (shelf,) = rg.ev("sample-place", "body1", "shelf").outputs[0]
    res = rg.ev("test-visible", "body1", shelf, "camera")
    assert not res.ok and "not visible" in res.reason  # under the shelf's ceiling


def test_cook_ik_gives_a_base_pose_and_base_motions(ck: Fam) -> None:
    p = ck.state["bodies"]["body1"]
    res = next(r for g in ck.model.grasps("body1") if (r := ck.ev("inverse-kinematics", "body1", p, g)).ok)
    bq, t = res.outputs[0]
    assert len(bq) == 3 and all(len(q) == 10 for q in t["path"]) and t["path"][0][:3] == bq
    q0 = ck.model.initial_values()["q0"]
    move = ck.ev("plan-base-motion", q0, bq)
    assert move.ok and move.outputs[0][0]["path"][-1][:3] == bq
    # a base pose inside the sink counter is rejected
    sink = ck.scene.surface("sink_counter").pose
    bad = ck.ev("plan-base-motion", q0, [sink[0], sink[1], 0.0])
    assert not bad.ok and "collision" in bad.reason


def test_cook_holding_base_motion(ck: Fam) -> None:
    p = ck.state["bodies"]["body1"]
    g = ck.model.grasps("body1")[0]
    res = ck.ev("inverse-kinematics", "body1", p, g, seed=3)
    assert res.ok, res.reason
    bq, t = res.outputs[0]
    s = ck.model.apply_action(ck.state, "move_base", [None, bq, {"path": [t["path"][0]]}])
    s = ck.model.apply_action(s, "pick", ["body1", p, g, bq, t])
    (pose,) = ck.ev("sample-pose", "body1", "sink", state=s).outputs[0]
    res2 = next(
        r for k in range(5) if (r := ck.ev("inverse-kinematics", "body1", pose, g, state=s, seed=10 + k)).ok
    )
    bq2, _ = res2.outputs[0]
    move = ck.ev("plan-holding-base-motion", bq, bq2, "body1", g, state=s)
    assert move.ok, move.reason


@pytest.mark.parametrize(
    ("stream", "inputs"),
    [
        ("sample-pose", ("body2", "region2")),
        ("inverse-kinematics", ("body2", None, None)),
        ("plan-free-motion", (list(HOME), [0.3, 0.2, 0.0, -2.0, 0.0, 2.2, 0.7])),
    ],
)
def test_same_seed_same_output(t2: Fam, stream: str, inputs) -> None:
    if stream == "inverse-kinematics":
        inputs = ("body2", t2.state["bodies"]["body2"], t2.model.grasps("body2")[1])
    a = t2.ev(stream, *inputs, seed=42, samples=3)
    fresh = Fam("transport", 2)
    b = fresh.ev(stream, *inputs, seed=42, samples=3)
    c = t2.ev(stream, *inputs, seed=42, samples=3)
    assert a.ok and a.outputs == b.outputs == c.outputs
    if stream == "sample-pose":
        assert t2.ev(stream, *inputs, seed=43, samples=3).outputs != a.outputs


def test_rrt_path_deterministic_per_seed(t2: Fam) -> None:
    # a goal that needs RRTConnect (straight line blocked by body2)
    moved = _moved(t2, "body2", [0.45, -0.35, 0.11, 0.0])
    g = t2.model.grasps("body1")[0]
    q, _ = t2.ev("inverse-kinematics", "body1", t2.state["bodies"]["body1"], g, state=moved).outputs[0]
    other = [0.9, 0.3, 0.0, -2.0, 0.0, 2.3, 0.7]
    runs = [t2.ev("plan-free-motion", other, q, state=moved, seed=7).outputs for _ in range(2)]
    assert runs[0] == runs[1]


def test_bad_requests_are_results_not_exceptions(t2: Fam) -> None:
    assert "unknown stream" in t2.ev("fly", "body1").reason
    res = t2.ev("inverse-kinematics", "body9", [0, 0, 0, 0], {"name": "x", "tf": [0] * 7})
    assert not res.ok and "bad inputs" in res.reason


def test_backend_rejects_invalid_scene() -> None:
    scene = scene_to_json(make_scene("transport", 1))
    scene["robot"]["kind"] = "ur5"
    with pytest.raises(SceneError, match="unknown robot 'ur5'"):
        BACKEND.build_world(scene)


def test_streams_follow_the_state_not_the_world_history(t2: Fam) -> None:
    # evaluations in other states in between do not change the answer for a given state and seed
    a = t2.ev("sample-pose", "body2", "region1", seed=5, samples=4)
    t2.ev("sample-pose", "body1", "region2", state=_moved(t2, "body2", [0.45, -0.35, 0.11, 0.0]), seed=9)
    t2.ev("plan-free-motion", list(HOME), [0.5, 0.1, 0.0, -2.0, 0.0, 2.1, 0.7], seed=2)
    assert t2.ev("sample-pose", "body2", "region1", seed=5, samples=4).outputs == a.outputs


@pytest.mark.parametrize("bodies", [2, 3, 4])
def test_every_blocker_alone_blocks_the_target(bodies: int) -> None:
    """The instances genuinely need the blockers moved: any one of them in place makes every top grasp of
    body1 fail (transport-3 needs two relocations, as in the paper's Fig. 8); with none, it succeeds."""
    away = [[0.4 + 0.08 * k, -0.38, 0.11, 0.0] for k in range(3)]
    for seed in range(4):
        f = Fam("transport", bodies, seed)
        p1 = f.state["bodies"]["body1"]
        for keep in [*range(2, bodies + 1), None]:
            state = f.model.initial_state()
            for k in range(2, bodies + 1):
                if k != keep:
                    state["bodies"][f"body{k}"] = away[k - 2]
            ok = [f.ev("inverse-kinematics", "body1", p1, g, state=state).ok for g in f.model.grasps("body1")]
            assert any(ok) if keep is None else not any(ok), (seed, keep, ok)
        BACKEND.close_world(f.world)


def test_world_pool_serves_threads() -> None:
    from concurrent.futures import ThreadPoolExecutor

    from domains.pybullet.backend import WorldPool

    f = Fam("transport", 1)
    pool = WorldPool(scene_to_json(f.scene), size=2)
    reqs = [EvalRequest("sample-pose", ("body1", "region2"), f.state, s, 2) for s in range(8)]
    with ThreadPoolExecutor(2) as ex:
        threaded = list(ex.map(pool.evaluate, reqs))
    assert [r.outputs for r in threaded] == [pool.evaluate(r).outputs for r in reqs]
    pool.close()


def test_cook_bodies_are_out_of_reach_from_the_start_base(ck: Fam) -> None:
    """The base must drive: from q0 the arm reaches none of the bodies on the table."""
    from domains.pybullet.streams.kinematics import arm_ik

    q0 = ck.model.initial_values()["q0"]
    ck.world.set_state(ck.state)
    rng = np.random.default_rng(0)
    for b in ("body1", "body2"):
        for g in ck.model.grasps(b):
            path, why = arm_ik(ck.world, b, ck.state["bodies"][b], g, rng, list(q0))
            assert path is None and ("did not converge" in why or "outside the joint limits" in why), why


_CHILD = """
import json, sys
from domains.registry import make_model, make_scene
from domains.scene import scene_to_json
from services.planner.evaluation import EvalRequest
from domains.pybullet.backend import PybulletBackend
be = PybulletBackend()
scene = make_scene("transport", 2, 0)
world = be.build_world(scene_to_json(scene))
model = make_model(scene)
state = model.initial_state()
req = json.loads(sys.argv[1])
res = be.evaluate(world, EvalRequest(req["stream"], tuple(req["inputs"]), state, req["seed"], req["samples"]))
print(json.dumps(res.outputs))
"""


def test_another_process_gives_the_same_output(t2: Fam) -> None:
    """Any worker can serve any request: a fresh process returns the same outputs for the same seed."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    g = t2.model.grasps("body2")[1]

    def low(pose):  # the grasp configuration of body1 at pose: the hand down among the bodies
        _, t = t2.ev("inverse-kinematics", "body1", pose, t2.model.grasps("body1")[0]).outputs[0]
        return t["path"][t["grasp_index"]]

    a, b = low([0.45, -0.35, 0.04, 0.0]), low([0.62, 0.42, 0.04, 0.0])
    rrt = t2.ev("plan-free-motion", a, b, seed=11).outputs[0][0]["path"]
    assert len(rrt) > 2  # the straight line is blocked: this one is RRTConnect's
    for stream, inputs in [
        ("sample-pose", ["body2", "region2"]),
        ("inverse-kinematics", ["body2", t2.state["bodies"]["body2"], g]),
        ("plan-free-motion", [a, b]),
    ]:
        req = {"stream": stream, "inputs": inputs, "seed": 11, "samples": 2}
        out = subprocess.run(
            [sys.executable, "-c", _CHILD, json.dumps(req)],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).resolve().parents[3],
        )
        here = t2.ev(stream, *inputs, seed=11, samples=2).outputs
        assert json.loads(out.stdout.strip().splitlines()[-1]) == json.loads(json.dumps(here)), stream
