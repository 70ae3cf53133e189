"""Hand-composed plans: stream call sequences run against the real backend (no search).

``Composer(scene).transfer("body1", "region2")`` runs sample-grasp, inverse-kinematics at the current
pose, plan-free-motion, pick, sample-pose, inverse-kinematics there, plan-holding-motion and place, each
in the state that the previous actions produced (the mobile variant uses the base motion streams).
Used by the pybullet tests and ``etamp bench streams`` (stream times on plans known to work).
"""

from __future__ import annotations

import time
from typing import Any

from domains.plan_file import PlanFile, build_plan_file
from domains.pybullet.backend import PybulletBackend
from domains.registry import make_model
from domains.scene import Scene, scene_to_json
from services.planner.evaluation import EvalRequest, EvalResult


class StreamFailed(AssertionError):
    """A stream of the composed plan failed (an assertion: in a test, a plan known to work broke)."""


class Composer:
    def __init__(self, scene: Scene, seed: int = 0):
        self.scene = scene
        self.backend = PybulletBackend()
        self.world = self.backend.build_world(scene_to_json(scene))
        self.model = make_model(scene)
        self.state = self.model.initial_state()
        self.values = self.model.initial_values()
        self.actions: list[tuple[str, list[Any]]] = []
        self.seed = seed
        self.calls: list[tuple[str, EvalResult]] = []
        self.cpu_s: list[float] = []

    def eval(self, stream: str, *inputs: Any, samples: int = 1) -> EvalResult:
        self.seed += 1
        cpu = time.process_time()
        request = EvalRequest(stream, tuple(inputs), self.state, self.seed, samples)
        res = self.backend.evaluate(self.world, request)
        self.cpu_s.append(time.process_time() - cpu)  # this process's CPU: robust to a loaded machine
        self.calls.append((stream, res))
        return res

    def call(self, stream: str, *inputs: Any, samples: int = 1) -> list[Any]:
        res = self.eval(stream, *inputs, samples=samples)
        if not res.ok:
            raise StreamFailed(f"{stream} failed: {res.reason}")
        return res.outputs[0]

    def act(self, name: str, *args: Any) -> None:
        self.state = self.model.apply_action(self.state, name, list(args))
        self.actions.append((name, list(args)))

    def conf(self) -> list[float]:
        return list(self.state["robot"])

    def _grasp_stream(self) -> str:
        return "sample-grasp-direction" if self.scene.family == "regrasp" else "sample-grasp"

    def pick(self, body: str, grasp: dict | None = None) -> tuple[dict, Any]:
        pose = self.state["bodies"][body]
        grasps = (
            [grasp]
            if grasp
            else [c[0] for c in self.model.discrete_choices(self._grasp_stream(), [body, pose], self.state)]
        )
        last = None
        for g in grasps:
            res = self.eval("inverse-kinematics", body, pose, g)
            if not res.ok:
                last = res.reason
                continue
            q, t = res.outputs[0]
            self._move(q, None)
            self.act("pick", body, pose, g, q, t)
            return g, q
        raise StreamFailed(f"no grasp of {body} works: {last}")

    def _move(self, q: Any, held: tuple[str, dict] | None) -> None:
        mobile = self.world.mobile
        cur = self.conf()[:3] if mobile else self.conf()
        if held is None:
            stream, action = (
                ("plan-base-motion", "move_base") if mobile else ("plan-free-motion", "move_free")
            )
            (t,) = self.call(stream, cur, q)
            self.act(action, cur, q, t)
        else:
            stream, action = (
                ("plan-holding-base-motion", "move_base_holding")
                if mobile
                else ("plan-holding-motion", "move_holding")
            )
            (t,) = self.call(stream, cur, q, *held)
            self.act(action, cur, q, *held, t)

    def place(self, body: str, region: str, grasp: dict, tries: int = 20) -> list[float]:
        stream = "sample-place" if self.scene.family == "regrasp" else "sample-pose"
        last = None
        for _ in range(tries):
            (pose,) = self.call(stream, body, region)
            res = self.eval("inverse-kinematics", body, pose, grasp)
            if not res.ok:
                last = res.reason
                continue
            q, t = res.outputs[0]
            self._move(q, (body, grasp))
            self.act("place", body, pose, grasp, q, t)
            return pose
        raise StreamFailed(f"no placement of {body} in {region} is reachable: {last}")

    def transfer(self, body: str, region: str) -> None:
        """Pick and place as one step: on failure the state and the actions are as before."""
        state, n = self.state, len(self.actions)
        try:
            g, _ = self.pick(body)
            self.place(body, region, g)
        except StreamFailed:
            self.state, self.actions = state, self.actions[:n]
            raise

    def plan_file(self) -> PlanFile:
        return build_plan_file(self.scene, self.actions)

    def close(self) -> None:
        self.backend.close_world(self.world)
