"""A configuration's collision verdict does not depend on the configuration checked before it.

Bullet keeps a pair's contact points from one detection to the next and only refreshes them; a body put
somewhere new while it touches another (the held body within its tolerance of a neighbour) reported a
stale point centimetres deep. On the inverse-kinematics path of transport-3 seed 1 (body2, top grasp) three
states changed verdict with the state checked just before them; the world now drops the cached contacts
of every body it moves (World._fresh_contacts).
"""

from __future__ import annotations

from domains.pybullet.backend import PybulletBackend
from domains.pybullet.motion import interpolate
from domains.registry import make_model, make_scene
from domains.scene import scene_to_json
from services.planner.evaluation import EvalRequest


def test_a_verdict_is_the_same_whatever_was_checked_before() -> None:
    scene = make_scene("transport", 3, 1)
    backend = PybulletBackend()
    world = backend.build_world(scene_to_json(scene))
    try:
        model = make_model(scene)
        state = model.initial_state()
        body, pose = "body2", state["bodies"]["body2"]
        grasp = next(c[0] for c in model.discrete_choices("sample-grasp", [body, pose], state))
        result = backend.evaluate(world, EvalRequest("inverse-kinematics", (body, pose, grasp), state, 3, 1))
        assert result.ok, result.reason
        path = interpolate(result.outputs[0][1]["path"])

        def verdicts(conf: list[float]) -> tuple[bool, bool]:
            out = []
            for held in (False, True):  # the body resting under the fingers, then in the hand
                world.set_target(body, pose, grasp)
                if held:
                    world.attach(body, grasp)
                world.set_conf(conf)
                out.append(world.collision() is None)
            return out[0], out[1]

        changed = []
        for k in range(len(path)):
            seen = set()
            for before in (k - 1, k - 4, k + 3):
                verdicts(path[min(max(before, 0), len(path) - 1)])
                seen.add(verdicts(path[k]))
            if len(seen) > 1:
                changed.append(k)
        assert not changed, f"states whose verdict depends on the state checked before: {changed}"
    finally:
        world.close()
