"""Replay a plan file densely in the planner's own pybullet world: the second opinion behind
``etamp validate --pybullet`` (the independent validator is ``services/validator``).

Checks: every trajectory starts where the robot is (continuity); no collision at any interpolated state
(robot vs world, held body vs world, self-collision), at ``step`` (0.01 rad / m) between states; picks
grasp the body where it stands and places release it where the plan says, on a surface; the held body
follows the hand; symbolic preconditions with geometry (clean/cook on their regions, cleaned before
cooked, detected before picked in regrasp); the goal holds at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from domains.grasps import hand_pose
from domains.plan_file import ACTION_PARAMS, PlanFile
from domains.pybullet import motion
from domains.pybullet.streams.vision import visible
from domains.pybullet.world import World
from domains.registry import make_model
from domains.scene import Scene, SceneError, parse_scene, supported_in
from domains.verdict import verdict

CONTINUITY_TOL = 1e-4  # joint units between the end of one trajectory and the start of the next
GRASP_POS_TOL = 5e-3
POSE_TOL = 5e-3


@dataclass
class Report:
    ok: bool = True
    issues: list[str] = field(default_factory=list)
    actions: int = 0
    states_checked: int = 0
    step: float = 0.01
    goal: list[list[str]] = field(default_factory=list)

    def fail(self, where: str, msg: str) -> None:
        self.ok = False
        self.issues.append(f"{where}: {msg}")

    def text(self) -> str:
        """The verdict as ``etamp validate`` prints it (domains/verdict.py; the independent validator keeps
        its own copy, services/validator/report.py, to share no code with the planner)."""
        checked = f"{self.actions} actions, {self.states_checked} states checked at {self.step} rad/m steps"
        text = verdict(self.ok, checked, self.issues)
        return f"{text}\n  goal reached: {self.goal}" if self.ok else text  # ok: no issues to list


def _same_grasp(a: dict | None, b: dict | None) -> bool:
    if a is None or b is None:
        return a is b
    return all(abs(x - y) < 1e-6 for x, y in zip(a["tf"], b["tf"], strict=True))


def _check_path(
    world: World, path: list[list[float]], follow: bool, step: float, report: Report, where: str
) -> bool:
    lower = [-math.inf] * (world.dof - 7) + list(world.lower)
    upper = [math.inf] * (world.dof - 7) + list(world.upper)
    for k, q in enumerate(motion.interpolate(path, step)):
        bounds = zip(q, lower, upper, strict=True)
        out = [j for j, (v, lo, hi) in enumerate(bounds) if not lo - 1e-6 <= v <= hi + 1e-6]
        if out:  # joint limits of the URDF (the planner rounds to 1e-6)
            j = out[0]
            report.fail(where, f"joint {j} = {q[j]:.4f} outside its limits at interpolated state {k}")
            return False
        world.set_conf(q, follow=follow)
        report.states_checked += 1
        hit = world.collision()
        if hit:
            report.fail(where, f"collision at interpolated state {k}: {hit}")
            return False
    return True


def _angle(q1, q2) -> float:
    return 2 * math.acos(min(1.0, abs(sum(a * b for a, b in zip(q1, q2, strict=True)))))


def validate_plan(plan: PlanFile | dict[str, Any], step: float = 0.01) -> Report:
    report = Report(step=step)
    if isinstance(plan, dict):
        try:
            plan = PlanFile.model_validate(plan)
        except Exception as exc:  # pydantic's message names the bad field
            report.fail("plan file", f"not a valid plan file: {exc}")
            return report
    report.actions = len(plan.actions)
    if plan.status != "succeeded":
        report.fail("plan", f"status is {plan.status!r} ({plan.reason or 'no reason'}): nothing to replay")
        return report
    try:
        scene = parse_scene(plan.scene)
    except SceneError as exc:
        report.fail("scene", str(exc))
        return report
    report.goal = scene.goal
    world = World(scene)
    try:
        _replay(world, scene, plan, step, report)
    finally:
        world.close()
    return report


def _replay(world: World, scene: Scene, plan: PlanFile, step: float, report: Report) -> None:
    model = make_model(scene)
    state = model.initial_state()
    cleaned: set[str] = set()
    cooked: set[str] = set()
    detected: list[tuple[str, list[float]]] = []  # (body, pose) pairs: Detected ?b ?p
    for i, act in enumerate(plan.actions):
        where = f"action {i} {act.name}"
        if act.name not in ACTION_PARAMS or any(k not in act.values for k in ACTION_PARAMS[act.name]):
            report.fail(
                where, f"unknown action or missing parameters (expected {ACTION_PARAMS.get(act.name)})"
            )
            return
        v = act.values
        traj = act.trajectory
        world.set_state(state)
        if "t" in v:
            if not traj:
                report.fail(where, "no trajectory")
                return
            if any(len(q) != world.dof for q in traj):
                report.fail(where, f"trajectory waypoints must have {world.dof} values")
                return
            gap = max(abs(a - b) for a, b in zip(traj[0], state["robot"], strict=True))
            if gap > CONTINUITY_TOL:
                report.fail(
                    where, f"trajectory starts {gap:.4f} away from where the robot is (discontinuous)"
                )
        held = state.get("held")
        if act.name in ("move_free", "move_base"):
            if held is not None:
                report.fail(where, f"moves with an empty hand but holds {held['body']}")
            _check_path(world, traj, True, step, report, where)
        elif act.name in ("move_holding", "move_base_holding"):
            if held is None or held["body"] != v["b"] or not _same_grasp(held["grasp"], v["g"]):
                report.fail(
                    where,
                    f"should hold {v['b']} with grasp {v['g'].get('name')}, holds {held and held['body']}",
                )
            _check_path(world, traj, True, step, report, where)
        elif act.name in ("pick", "place"):
            _pick_place(
                world, scene, act.name, v, traj, act.grasp_index, state, step, report, where, detected
            )
        elif act.name in ("clean", "cook"):
            b, r = v["b"], v["r"]
            if (held is not None and held["body"] == b) or not supported_in(scene, b, state["bodies"][b], r):
                report.fail(where, f"{b} is not on {r}")
            if act.name == "cook" and b not in cleaned:
                report.fail(where, f"{b} is cooked before it was cleaned")
            (cleaned if act.name == "clean" else cooked).add(b)
        elif act.name == "detect-body":
            b, pose = v["b"], v["p"]
            if math.dist(state["bodies"][b][:3], pose[:3]) > POSE_TOL or not visible(world, b, pose):
                report.fail(where, f"{b} is not visible at {pose[:3]} from the camera")
            detected.append((b, list(pose)))
        state = model.apply_action(state, act.name, [v[k] for k in ACTION_PARAMS[act.name]])
        if traj:
            state["robot"] = list(
                traj[-1]
            )  # the robot ends where its trajectory does, whatever values.t says
    _check_goal(scene, state, cleaned, cooked, report)


def _pick_place(world, scene, name, v, traj, gi, state, step, report: Report, where: str, detected) -> None:
    b, pose, g = v["b"], v["p"], v["g"]
    held = state.get("held")
    if gi is None or not 0 <= gi < len(traj):
        report.fail(where, "trajectory has no valid grasp_index")
        return
    if name == "pick":
        if held is not None:
            report.fail(where, f"hand already holds {held['body']}")
        if math.dist(state["bodies"][b][:3], pose[:3]) > POSE_TOL:
            report.fail(where, f"{b} is not at the pose it is picked from")
        if scene.family == "regrasp" and not any(
            d == b and math.dist(dp[:3], pose[:3]) <= POSE_TOL for d, dp in detected
        ):
            report.fail(where, f"{b} picked before it was detected")
        world.set_target(b, pose, g)  # an obstacle that only the finger pads may touch, at the grasp
        _check_path(world, traj[: gi + 1], False, step, report, where)
    else:
        if held is None or held["body"] != b or not _same_grasp(held["grasp"], g):
            report.fail(where, f"places {b} but holds {held and held['body']}")
            world.attach(b, g)
        _check_path(world, traj[: gi + 1], True, step, report, where)
    world.set_conf(traj[gi], follow=False)
    hp, hq = world.hand_pose()
    want = hand_pose(pose, g)
    if math.dist(hp, want[0]) > GRASP_POS_TOL or _angle(hq, want[1]) > 0.05:
        report.fail(
            where,
            f"the hand is {math.dist(hp, want[0]) * 1000:.1f} mm from the grasp of {b} at the grasp waypoint",
        )
    if name == "place":
        if not any(supported_in(scene, b, pose, r.name) for r in scene.regions):
            report.fail(where, f"{b} is released at {pose[:3]}, not resting on any region")
        world.set_target(b, pose, g)
        _check_path(world, traj[gi:], False, step, report, where)
    else:
        world.attach(b, g)
        _check_path(world, traj[gi:], True, step, report, where)


def _check_goal(scene: Scene, state: dict, cleaned: set[str], cooked: set[str], report: Report) -> None:
    held = state.get("held")
    for atom in scene.goal:
        pred, args = atom[0], atom[1:]
        if pred == "On":
            b, r = args
            ok = not (held and held["body"] == b) and supported_in(scene, b, state["bodies"][b], r)
        elif pred == "Cooked":
            ok = args[0] in cooked
        elif pred == "Cleaned":
            ok = args[0] in cleaned
        elif pred == "Holding":
            ok = bool(held) and held["body"] == args[0]
        else:
            report.fail("goal", f"cannot check goal atom {atom}")
            continue
        if not ok:
            report.fail("goal", f"{atom} does not hold at the end of the plan")
