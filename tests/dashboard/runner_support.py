"""A deterministic job runner for the dashboard's tests, until the real coordinator is wired in.

It follows the ``services.jobs.runner_protocol.JobRunner`` contract like ``tests/api/runner_support.py`` and
adds what the dashboard shows: growing best reward and tree size, skeleton summaries, a plan in the plan-file
layout (``domains/plan_file.py``: actions with ``values`` and ``trajectory``, the plan's ``skeleton``), and a
real Rerun recording written with rerun-sdk (a table, two boxes, the arm's trajectory, the reward curve)
so that the embedded viewer has something to load. The ``runner`` fixture in conftest.py builds it;
swap that fixture for the coordinator's runner to run the same browser tests end to end.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from services.coordinator.spec import JobOutcome, JobSpec

FAIL_REASON = "no skeleton reached the goal within the budget; raise k or budget_s"


class RecordingRunner:
    def __init__(
        self, *, steps: int = 8, step_s: float = 0.05, fail_seeds: frozenset[int] = frozenset({13})
    ) -> None:
        self.steps = steps
        self.step_s = step_s
        self.fail_seeds = fail_seeds  # spec.seed values whose job fails with FAIL_REASON
        self.hold_seeds: set[int] = set()  # spec.seed values whose job runs until cancelled (or its budget)
        self.running = 0
        self._lock = threading.Lock()

    def run(
        self,
        job_id: str,
        spec: JobSpec,
        *,
        progress: Any,
        cancel: threading.Event,
        recording_path: Path | None,
    ) -> JobOutcome:
        with self._lock:
            self.running += 1
        try:
            return self._run(job_id, spec, progress, cancel, recording_path)
        finally:
            with self._lock:
                self.running -= 1

    def _run(
        self, job_id: str, spec: JobSpec, progress: Any, cancel: threading.Event, recording_path: Path | None
    ) -> JobOutcome:
        t0 = time.monotonic()
        rewards: list[float] = []
        progress({"phase": "skeletons", "skeletons_tried": 0, "elapsed_s": 0.0, "busy_workers": 0})
        i = 0
        while True:
            i += 1
            if cancel.wait(self.step_s):
                return JobOutcome(status="cancelled", stats={"iterations": i - 1})
            elapsed = time.monotonic() - t0
            if elapsed > spec.budget_s:
                return JobOutcome(
                    status="failed", reason=f"budget of {spec.budget_s} s exhausted after {i} iterations"
                )
            reward = round(1.0 - 0.8 / i, 4)  # eq. 13 style: rises towards 1 as playouts get deeper
            rewards.append(reward)
            tried = min(1 + i // 3, spec.k)
            progress(
                {
                    "phase": "search",
                    "iterations": 4 * i,
                    "tree_nodes": 5 * i * i,
                    "evaluations": 11 * i,
                    "skeletons_tried": tried,
                    "best_reward": reward,
                    "best_cost": None,
                    "elapsed_s": round(elapsed, 3),
                    "busy_workers": 1,
                    "skeletons": [
                        {
                            "index": s,
                            "cost": 4 + s,
                            "visits": 4 * i // (s + 1),
                            "best_reward": reward / (s + 1),
                        }
                        for s in range(tried)
                    ],
                }
            )
            if i >= self.steps and spec.seed not in self.hold_seeds:
                break
        if spec.seed in self.fail_seeds:
            return JobOutcome(status="failed", reason=FAIL_REASON, stats={"iterations": 4 * i})
        plan = plan_file(spec, time.monotonic() - t0)
        if recording_path is not None:
            write_recording(recording_path, job_id, plan, rewards)
        return JobOutcome(
            status="succeeded", plan=plan, stats={"best_cost": plan["cost"], "iterations": 4 * i}
        )

    def workers(self) -> list[dict[str, Any]]:
        with self._lock:
            busy = self.running
        return [
            {"id": f"local-{n}", "host": "127.0.0.1", "busy": 1 if n < busy else 0, "alive": True}
            for n in range(2)
        ]

    def close(self) -> None:
        pass


HOME = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def _trajectory(start: list[float], goal: list[float], n: int = 12) -> list[list[float]]:
    a, b = np.asarray(start), np.asarray(goal)
    return [[round(float(x), 4) for x in a + t * (b - a)] for t in np.linspace(0.0, 1.0, n)]


def plan_file(spec: JobSpec, time_s: float) -> dict[str, Any]:
    """A pick-and-place plan in the plan-file layout (the values a real plan would carry, made up)."""
    pre = [0.3, 0.2, 0.0, -2.0, 0.0, 2.2, 0.8]
    post = [-0.4, 0.3, 0.0, -1.9, 0.0, 2.2, 0.8]
    t1, t2, t3 = _trajectory(HOME, pre), _trajectory(pre, post), _trajectory(post, HOME)
    pose1 = {"position": [0.5, 0.2, 0.02], "orientation": [0, 0, 0, 1]}
    pose2 = {"position": [0.4, -0.3, 0.02], "orientation": [0, 0, 0, 1]}
    grasp = {"index": 0, "approach": "top"}
    actions = [
        {
            "name": "move_free",
            "args": ["q0", "#q1", "#t1"],
            "values": {"q1": HOME, "q2": pre, "t": {"path": t1}},
            "trajectory": t1,
        },
        {
            "name": "pick",
            "args": ["body1", "p1", "#g1", "#q1", "#t2"],
            "values": {"b": "body1", "p": pose1, "g": grasp, "q": pre, "t": {"path": t1[-2:]}},
            "trajectory": t1[-2:],
            "grasp_index": 1,
        },
        {
            "name": "move_holding",
            "args": ["#q1", "#q2", "body1", "#g1", "#t3"],
            "values": {"q1": pre, "q2": post, "b": "body1", "g": grasp, "t": {"path": t2}},
            "trajectory": t2,
        },
        {
            "name": "place",
            "args": ["body1", "#p2", "#g1", "#q2", "#t4"],
            "values": {"b": "body1", "p": pose2, "g": grasp, "q": post, "t": {"path": t2[-2:]}},
            "trajectory": t2[-2:],
            "grasp_index": 1,
        },
        {
            "name": "move_free",
            "args": ["#q2", "q0", "#t5"],
            "values": {"q1": post, "q2": HOME, "t": {"path": t3}},
            "trajectory": t3,
        },
    ]
    skeleton = {
        "index": 0,
        "cost": 5.0,
        "level": 1,
        "steps": [
            {"type": "stream", "name": "sample-grasp", "inputs": ["body1"], "outputs": ["#g1"]},
            {
                "type": "stream",
                "name": "inverse-kinematics",
                "inputs": ["body1", "p1", "#g1"],
                "outputs": ["#q1", "#t2"],
            },
            {"type": "action", "name": "pick", "args": ["body1", "p1", "#g1", "#q1", "#t2"]},
            {"type": "stream", "name": "sample-pose", "inputs": ["body1", "region2"], "outputs": ["#p2"]},
            {"type": "action", "name": "place", "args": ["body1", "#p2", "#g1", "#q2", "#t4"]},
        ],
    }
    return {
        "version": 1,
        "status": "succeeded",
        "time_s": round(time_s, 3),
        "cost": 10.0 + spec.seed,
        "skeleton": skeleton,
        "stats": {},
        "scene": {"family": spec.task.family},
        "robot_dof": 7,
        "actions": actions,
    }


def write_recording(path: Path, job_id: str, plan: dict[str, Any], rewards: list[float]) -> None:
    """A small real recording: the scene, the plan's end-effector path on the "plan" timeline, metrics."""
    import rerun as rr

    rec = rr.RecordingStream("etamp", recording_id=job_id)
    rec.save(str(path))
    rec.log(
        "world/table",
        rr.Boxes3D(
            centers=[[0.45, 0.0, -0.02]],
            half_sizes=[[0.4, 0.6, 0.02]],
            colors=[[150, 120, 90]],
            fill_mode="solid",
        ),
        static=True,
    )
    rec.log(
        "world/regions",
        rr.Boxes3D(
            centers=[[0.5, 0.2, 0.001], [0.4, -0.3, 0.001]],
            half_sizes=[[0.1, 0.1, 0.001]] * 2,
            colors=[[90, 160, 90], [90, 90, 200]],
            labels=["region1", "region2"],
        ),
        static=True,
    )
    for i, reward in enumerate(rewards):
        rec.set_time("iteration", sequence=i)
        rec.log("search/best_reward", rr.Scalars(reward))
    path_points = [
        [0.5 - 0.1 * np.sin(a), 0.2 - 0.5 * a / np.pi, 0.02 + 0.25 * np.sin(a)]
        for a in np.linspace(0, np.pi, 24)
    ]
    rec.log("world/plan/path", rr.LineStrips3D([path_points], colors=[[47, 111, 237]]), static=True)
    for step, point in enumerate(path_points):
        rec.set_time("plan", duration=0.1 * step)
        rec.log(
            "world/body1",
            rr.Boxes3D(centers=[point], half_sizes=[[0.03, 0.03, 0.03]], colors=[[220, 80, 60]]),
        )
    rec.log("plan/summary", rr.TextLog(f"{len(plan['actions'])} actions, cost {plan['cost']}"), static=True)
    rec.disconnect()  # writes the footer: the file is complete
