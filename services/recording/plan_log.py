"""The world and the plans as the recording logs them: the scene and the robot at time 0, and each plan
the search finds animated on the ``plan`` timeline (replacing the previous plan's animation), with its
steps as a document. Runs on the recording's own thread (``JobRecording`` queues it)."""

from __future__ import annotations

import json
import math
import threading
from typing import Any

import numpy as np
import rerun as rr

from services.recording import paths
from services.recording.plan import PlanAnimation, animate, replacement_grid, step_index
from services.recording.robot import Kinematics, yaw_quat
from services.recording.timelines import SearchTimelines, at_zero
from services.recording.world import log_robot_meshes, log_world, robot_pose_columns, start_conf_of


def plan_key(plan: dict[str, Any]) -> str:
    """What makes two plan files the same motion: their actions (names, arguments, trajectories)."""
    return json.dumps(
        [[a.get("name"), a.get("args"), a.get("trajectory")] for a in plan.get("actions", [])],
        sort_keys=True,
        default=str,
    )


class PlanLog:
    """``lock`` is the recording's: held around the lines this logs on the search timelines, which the
    search's thread writes too."""

    def __init__(self, timelines: SearchTimelines, lock: threading.RLock) -> None:
        self._tl = timelines
        self._lock = lock
        self.scene: dict[str, Any] | None = None  # the scene the world was logged with
        self._plans = 0  # plans animated so far
        self._plan_key: str | None = None  # the animated plan's actions, to skip animating it twice
        self._robot_times: np.ndarray | None = None  # plan-timeline times the robot was logged at so far
        self._body_times: dict[str, np.ndarray] = {}  # the same per body
        self._last_anim: PlanAnimation | None = None

    # ------------------------------------------------------------------ the world

    def world(self, scene: dict[str, Any]) -> None:
        rec = self._tl.rec
        log_world(rec, scene)
        log_robot_meshes(rec, scene)
        q0 = start_conf_of(scene)
        self._robot_at_zero(scene, q0)

    def _robot_at_zero(self, scene: dict[str, Any], q0: list[float]) -> None:
        robot = scene.get("robot", {}) or {}
        with Kinematics(robot.get("kind", "panda"), tuple(robot.get("base", (0, 0, 0, 0)))) as kin:
            names, pos, quat = kin.link_poses(q0)
            plat = kin.platform_pose(np.asarray(q0)) if kin.mobile else None
        zero = at_zero()
        for i, name in enumerate(names):
            self._tl.rec.send_columns(
                paths.link(name),
                indexes=zero,
                columns=rr.Transform3D.columns(translation=pos[i : i + 1], quaternion=quat[i : i + 1]),
            )
        if plat is not None:
            self._tl.rec.send_columns(
                paths.link(paths.PLATFORM),
                indexes=zero,
                columns=rr.Transform3D.columns(translation=plat[0][None], quaternion=plat[1][None]),
            )

    # ------------------------------------------------------------------ plans

    def plan(
        self,
        plan: dict[str, Any],
        scene: dict[str, Any] | None,
        speed: float,
        *,
        final: bool,
        found_at: float | None = None,
    ) -> None:
        """Animate ``plan`` on the ``plan`` timeline, replacing any earlier plan's animation; the final plan
        also gets its action lines (``log/plan``) and the job's closing line. The final plan is usually the
        last one animated already (the search found it): then only its lines are logged."""
        scene = scene or plan.get("scene") or self.scene
        if scene is None:
            raise ValueError("the plan file has no scene and world() was not called")
        key = plan_key(plan)
        if key != self._plan_key:
            anim = self._animate(plan, scene, speed)
            self._plan_key = key
            self._plans += 1
            self._log_steps(plan, anim, found_at)
        elif not final:
            return
        else:
            assert self._last_anim is not None  # the plan key is set only with an animation
            anim = self._last_anim
        if not final:
            return
        rec = self._tl.rec
        if anim.actions:
            starts = [t for t, _ in anim.actions]
            rec.send_columns(
                paths.LOG_PLAN,
                indexes=[rr.TimeColumn(paths.PLAN, duration=starts)],
                columns=rr.TextLog.columns(text=[s for _, s in anim.actions], level=["INFO"] * len(starts)),
            )
        status = plan.get("status", "succeeded")
        why = f" ({plan['reason']})" if plan.get("reason") else ""
        with self._lock:
            self._tl.text(
                paths.LOG_JOB,
                f"plan {status}{why}: {len(anim.actions)} actions, {anim.duration:.1f} s of motion, "
                f"cost {float(plan.get('cost', 0.0)):.3f}",
                "INFO" if status == "succeeded" else "WARN",
            )

    def _animate(self, plan: dict[str, Any], scene: dict[str, Any], speed: float) -> PlanAnimation:
        """Log the robot's links and the moved bodies along ``plan``, at its own frame times and at every
        frame time of earlier plans (there the new pose hides the old one: see ``replacement_grid``)."""
        rec = self._tl.rec
        robot = scene.get("robot", {}) or {}
        q0 = start_conf_of(scene)
        with Kinematics(robot.get("kind", "panda"), tuple(robot.get("base", (0, 0, 0, 0)))) as kin:
            anim = animate({**plan, "scene": scene}, kin, q0, speed=speed)
            grid = replacement_grid(anim.times, self._robot_times)
            robot_pose_columns(rec, kin, anim, times=grid, frames=step_index(anim.times, grid))
        self._robot_times = grid
        start = {b["name"]: b["pose"] for b in scene.get("bodies", [])}
        for name in sorted(set(anim.bodies) | set(self._body_times)):
            track = anim.bodies.get(name)
            times = np.asarray(track.times if track else [], float)
            positions = np.asarray(track.positions, float).reshape(-1, 3) if track else np.zeros((0, 3))
            quats = np.asarray(track.quats, float).reshape(-1, 4) if track else np.zeros((0, 4))
            body_grid = replacement_grid(times, self._body_times.get(name))
            if len(body_grid) == 0:
                continue
            if name in start and (len(times) == 0 or times[0] > 0.0):  # before it moves: where it started
                x, y, z, yaw = (float(v) for v in start[name])
                times = np.concatenate([[0.0], times])
                positions = np.concatenate([[[x, y, z]], positions])
                quats = np.concatenate([[yaw_quat(yaw)], quats])
            frames = step_index(times, body_grid)
            rec.send_columns(
                paths.body(name),
                indexes=[rr.TimeColumn(paths.PLAN, duration=body_grid)],
                columns=rr.Transform3D.columns(translation=positions[frames], quaternion=quats[frames]),
            )
            self._body_times[name] = body_grid
        self._last_anim = anim
        return anim

    def _log_steps(self, plan: dict[str, Any], anim: PlanAnimation, found_at: float | None) -> None:
        """The plan's steps as a document on the search timelines (the plan known at that time) and at 0 on
        the ``plan`` timeline (the newest one wins there)."""
        cost = float(plan.get("cost", math.nan))
        when = f", found at {found_at:.2f} s" if found_at is not None else ""
        lines = [
            f"**Plan {self._plans}**: cost {cost:.3f}, {len(anim.actions)} actions, "
            f"{anim.duration:.1f} s of motion{when}",
            "",
            *(f"{i + 1}. {text.split(': ', 1)[-1]}" for i, (_, text) in enumerate(anim.actions)),
        ]
        with self._lock:
            self._tl.now()
            self._tl.rec.set_time(paths.PLAN, duration=0.0)
            self._tl.rec.log(paths.PLAN_STEPS, rr.TextDocument("\n".join(lines), media_type="text/markdown"))
            if self._plans > 1:
                self._tl.text(
                    paths.LOG_SEARCH,
                    f"plan {self._plans} (cost {cost:.3f}) replaces the animation of plan {self._plans - 1}",
                )
