"""Replay a plan file action by action with the validator's own world and rules.

The robot's state advances along each action's ``trajectory`` (what the robot executes), never along the
planner's symbolic values; those are only compared with it. Per action:

- motions: the hand is empty (free) or holds the body with the grasp it was picked with (holding); every
  dense state within the joint limits, above the floor and collision-free; the held body rigid in the hand;
- pick: the body stands at the pose picked from (and, in regrasp, was detected there since it last moved);
  the approach is checked with the body as an obstacle that only the finger pads may touch, and only
  within the grasp tolerance; at the grasp waypoint the grasp frame is where the grasp puts it; the retreat
  carries the body;
- place: the body is released where the plan says, upright, resting on a region's surface with its
  footprint inside the region, overlapping nothing; the retreat treats it as an obstacle again;
- clean / cook: the body rests on a sink / stove region; it is cleaned before it is cooked;
- detect-body: the camera sees the body at its pose (own ray test);
- between actions: no joint jumps more than the step between consecutive dense states;
- at the end: every goal atom holds.
"""

from __future__ import annotations

import functools
import time
from typing import Any

import numpy as np

from services.validator import spatial, tolerances
from services.validator.plan import (
    HOLDING_MOTIONS,
    MOTIONS,
    ActionInfo,
    PlanFormatError,
    PlanInfo,
    read_plan,
)
from services.validator.report import Issue, Report
from services.validator.robot import GRASP_FRAME, RobotModel
from services.validator.sweep import Grip, Hit, Sweeper, interpolate
from services.validator.visibility import visible
from services.validator.world import (
    Solid,
    footprint_inside,
    make_body,
    make_surface,
    penetration,
    resting_region,
    support_gap,
)

VALUES_TOL = 1e-4  # the plan's symbolic values and its trajectory agree to the planner's rounding


@functools.lru_cache(maxsize=4)
def robot_model(kind: str) -> RobotModel:
    """Robot models are immutable after construction: one per kind per process (meshes load once)."""
    return RobotModel(kind)


def validate_plan(plan: Any, step: float = 0.01) -> Report:
    """Check a plan file (its JSON as a dict, or any object with ``model_dump``) densely at ``step``."""
    started = time.perf_counter()
    report = Report(step=step)
    data = plan.model_dump(mode="json") if hasattr(plan, "model_dump") else plan
    try:
        info = read_plan(data)
    except PlanFormatError as exc:
        report.add(Issue("plan", f"not a valid plan file: {exc}", name="plan file"))
        return report
    report.actions = len(info.actions)
    report.goal = info.scene.goal
    if info.status != "succeeded":
        report.add(
            Issue(
                "plan",
                f"status is {info.status!r} ({info.reason or 'no reason'}): nothing to replay",
                name="plan",
            )
        )
        return report
    if step <= 0:
        raise ValueError("step must be positive")
    try:
        robot = robot_model(info.scene.robot)
    except ValueError as exc:
        report.add(Issue("plan", str(exc), name="scene"))
        return report
    Replay(info, robot, step, report).run()
    report.elapsed_s = time.perf_counter() - started
    return report


def _grasp_matrix(g: Any) -> np.ndarray:
    if not isinstance(g, dict) or not isinstance(g.get("tf"), list) or len(g["tf"]) != 7:
        raise PlanFormatError(f"a grasp is {{'name', 'tf': [x, y, z, qx, qy, qz, qw]}}, got {g!r}"[:200])
    return spatial.from_pos_quat([float(v) for v in g["tf"]])


def _grasp_name(g: Any) -> str:
    return str(g.get("name", "?")) if isinstance(g, dict) else "?"


class Replay:
    def __init__(self, plan: PlanInfo, robot: RobotModel, step: float, report: Report):
        self.plan, self.scene, self.robot, self.step, self.report = plan, plan.scene, robot, step, report
        self.bodies: dict[str, Solid] = {n: make_body(b) for n, b in self.scene.bodies.items()}
        self.surfaces: list[Solid] = [make_surface(s) for s in self.scene.surfaces.values()]
        self.sweeper = Sweeper(robot, self.scene.base, self.scene.floor_z)
        self.conf: np.ndarray | None = None
        self.held: tuple[str, np.ndarray, Any] | None = None  # body, grasp matrix, grasp value
        self.cleaned: set[str] = set()
        self.cooked: set[str] = set()
        self.detected: dict[str, np.ndarray] = {}  # body -> pose (4x4) it was detected at

    # ------------------------------------------------------------ reporting

    def issue(
        self,
        act: ActionInfo | None,
        kind: str,
        message: str,
        step: int | None = None,
        objects: tuple[str, ...] = (),
        where: str | None = None,
    ) -> None:
        if act is None:
            self.report.add(Issue(kind, message, None, where or "plan", step, objects))
        else:
            self.report.add(Issue(kind, message, act.index, act.name, step, objects))

    def hit(self, act: ActionInfo, hits: list[Hit]) -> bool:
        for h in hits:
            self.issue(act, h.kind, h.message, h.step, h.objects)
        return bool(hits)

    # ------------------------------------------------------------ run

    def run(self) -> None:
        if self.plan.robot_dof != self.robot.dof:
            self.issue(
                None,
                "plan",
                f"robot_dof is {self.plan.robot_dof}, but a {self.robot.kind} has "
                f"{self.robot.dof} ({', '.join(self.robot.joint_names)})",
                where="plan file",
            )
            return
        try:
            self._check_initial()
            for act in self.plan.actions:
                if not self._action(act):
                    return  # the state after a malformed action is unknown: stop here
            self._check_goal()
        finally:
            self.report.states_checked = self.sweeper.states_checked

    def obstacles(self, *leave_out: str) -> list[Solid]:
        return self.surfaces + [b for n, b in self.bodies.items() if n not in leave_out]

    def _check_initial(self) -> None:
        where = "initial state"
        floor = self.scene.floor_z
        if floor is not None and self.scene.base[2] < floor - tolerances.FLOOR:
            self.issue(
                None,
                "floor",
                f"the robot base (z = {self.scene.base[2]:g}) is below the floor (z = {floor:g})",
                objects=("robot", "the floor"),
                where=where,
            )
        names = list(self.bodies)
        for a in names:
            why = self._unsupported(self.bodies[a])
            if why:
                self.issue(None, "placement", f"{a} {why}", objects=(a, "its support"), where=where)
        for i, a in enumerate(names):
            body = self.bodies[a]
            for other in [self.bodies[n] for n in names[i + 1 :]] + self.surfaces:
                depth = penetration(body.obj, other.obj)
                if depth > tolerances.OVERLAP:
                    self.issue(
                        None,
                        "placement",
                        f"{a} overlaps {other.name} ({depth * 1000:.1f} mm)",
                        objects=(a, other.name),
                        where=where,
                    )
        start = self.plan.start
        if start is None:
            first = next((a.trajectory[0] for a in self.plan.actions if a.trajectory), None)
            if first is None:
                return
            start = first
            self.report.notes.append(
                "the plan file does not say where the robot starts (no 'start'); "
                "the first trajectory's first waypoint is taken as the start"
            )
        self.conf = np.asarray(start, float)
        for hit in self.sweeper.sweep(self.conf[None], self.obstacles()):
            self.issue(
                None, hit.kind, f"the start configuration: {hit.message}", objects=hit.objects, where=where
            )

    def _unsupported(self, body: Solid) -> str:
        """Why ``body`` (upright, at its pose) does not stand on a surface or the floor ("" when it does)."""
        bottom = float(body.lowest(body.pose[None])[0])
        x, y = body.pose[0, 3], body.pose[1, 3]
        floor = self.scene.floor_z
        if floor is not None and abs(bottom - floor) <= tolerances.SUPPORT:
            return ""
        for s in self.scene.surfaces.values():
            local = spatial.invert(spatial.from_pose4(s.pose)) @ np.array([x, y, s.pose[2], 1.0])
            over = (
                abs(local[0]) <= s.size[0] / 2 + tolerances.SUPPORT
                and abs(local[1]) <= s.size[1] / 2 + tolerances.SUPPORT
            )
            if over and abs(bottom - s.top) <= tolerances.SUPPORT:
                return ""
        return f"stands on nothing: its bottom (z = {bottom:.3f}) is on no surface under its centre"

    # ------------------------------------------------------------ actions

    def _action(self, act: ActionInfo) -> bool:
        v = act.values
        try:
            if act.name in MOTIONS:
                return self._motion(act)
            if act.name in ("pick", "place"):
                return self._pick(act) if act.name == "pick" else self._place(act)
        except PlanFormatError as exc:
            self.issue(act, "plan", str(exc))
            return False
        body = v.get("b")
        if body not in self.bodies:
            self.issue(act, "plan", f"unknown body {body!r}; the scene has {sorted(self.bodies)}")
            return False
        if act.name in ("clean", "cook"):
            self._clean_cook(act, body, v["r"])
        elif act.name == "detect-body":
            self._detect(act, body, v["p"])
        return True

    def _trajectory(self, act: ActionInfo) -> list[list[float]] | None:
        traj = act.trajectory
        if not traj:
            self.issue(act, "plan", "no trajectory: every motion, pick and place needs its joint-space path")
            return None
        t = act.values.get("t")
        path = t.get("path") if isinstance(t, dict) else None
        if isinstance(path, list) and len(path) == len(traj):
            for k, (a, b) in enumerate(zip(path, traj, strict=True)):
                if (
                    len(a) != len(b)
                    or np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))) > VALUES_TOL
                ):
                    self.issue(
                        act,
                        "plan",
                        f"values.t.path differs from the trajectory at waypoint {k}: the "
                        "file contradicts itself (the trajectory is what is checked and executed)",
                        objects=("values.t", "trajectory"),
                    )
                    break
        elif path is not None:
            self.issue(
                act,
                "plan",
                f"values.t.path has {len(path) if isinstance(path, list) else '?'} waypoints, "
                f"the trajectory {len(traj)}: the file contradicts itself",
                objects=("values.t", "trajectory"),
            )
        self._continuity(act, traj[0])
        return traj

    def _continuity(self, act: ActionInfo, first: list[float]) -> None:
        if self.conf is None:
            self.conf = np.asarray(first, float)
            return
        d = np.abs(np.asarray(first, float) - self.conf)
        if self.robot.mobile:
            d[2] = abs(spatial.wrap(float(first[2] - self.conf[2])))
        j = int(np.argmax(d))
        if d[j] > self.step + tolerances.STEP_SLACK:
            name = self.robot.joint_names[j]
            self.issue(
                act,
                "continuity",
                f"the trajectory starts {d[j]:.4f} away from where the robot is "
                f"({name}): the robot would jump (more than the {self.step:g} step)",
                0,
                (name, "the previous configuration"),
            )

    def _check_values(self, act: ActionInfo, key: str, conf: list[float], step: int, what: str) -> None:
        value = act.values.get(key)
        if not isinstance(value, list):
            return
        mine = conf[:3] if self.robot.mobile and len(value) == 3 else conf
        if (
            len(value) != len(mine)
            or np.max(np.abs(np.asarray(value, float) - np.asarray(mine, float))) > VALUES_TOL
        ):
            self.issue(
                act,
                "plan",
                f"values.{key} is not the trajectory's {what}: the file contradicts itself",
                step,
                (f"values.{key}", "trajectory"),
            )

    def _motion(self, act: ActionInfo) -> bool:
        traj = self._trajectory(act)
        if traj is None:
            return False
        v = act.values
        grip = None
        if act.name in HOLDING_MOTIONS:
            grip = self._holding(act, v["b"], v["g"])
        elif self.held is not None:
            self.issue(
                act,
                "held",
                f"moves with an empty hand but holds {self.held[0]}",
                0,
                ("the hand", self.held[0]),
            )
            grip = Grip(self.bodies[self.held[0]], self.held[1])
        dense = interpolate(traj, self.step)
        self.hit(
            act, self.sweeper.sweep(dense, self.obstacles(*([grip.solid.name] if grip else [])), held=grip)
        )
        self._check_values(act, "q1" if "q1" in v else "bq1", traj[0], 0, "first waypoint")
        self._check_values(act, "q2" if "q2" in v else "bq2", traj[-1], len(dense) - 1, "last waypoint")
        self.conf = np.asarray(traj[-1], float)
        if grip is not None:
            self._carry(grip, traj[-1])
        return True

    def _holding(self, act: ActionInfo, body: str, g: Any) -> Grip | None:
        """The grip a holding action claims, checked against what the hand really holds."""
        if body not in self.bodies:
            raise PlanFormatError(f"unknown body {body!r}; the scene has {sorted(self.bodies)}")
        claimed = _grasp_matrix(g)
        if self.held is None:
            self.issue(act, "held", f"should hold {body}, but the hand is empty", 0, ("the hand", body))
            return None
        name, grasp, value = self.held
        if name != body:
            self.issue(act, "held", f"should hold {body}, but holds {name}", 0, ("the hand", body))
        else:
            shift = float(np.linalg.norm(claimed[:3, 3] - grasp[:3, 3]))
            turn = spatial.rotation_angle(claimed, grasp)
            if shift > tolerances.GRASP_CHANGE or turn > tolerances.GRASP_CHANGE:
                self.issue(
                    act,
                    "held",
                    f"claims a grasp of {body} ({_grasp_name(g)}) {shift * 1000:.1f} mm and "
                    f"{turn:.3f} rad away from the one it was picked with ({_grasp_name(value)}): the held "
                    "body cannot move in the hand",
                    0,
                    ("the hand", body),
                )
        return Grip(self.bodies[name], grasp)

    def _carry(self, grip: Grip, conf: list[float]) -> None:
        """Move the held body with the hand to the configuration ``conf``."""
        hand = self.robot.forward(np.asarray(conf, float)[None], self.scene.base)[GRASP_FRAME][0]
        grip.solid.place(hand @ grip.body_from_hand)

    def _grasp_index(self, act: ActionInfo, traj: list[list[float]]) -> int | None:
        gi = act.grasp_index
        if gi is None or not 0 <= gi < len(traj):
            self.issue(
                act, "plan", f"grasp_index {gi} is not a waypoint of the {len(traj)}-waypoint trajectory"
            )
            return None
        return gi

    def _hand_at_grasp(
        self, act: ActionInfo, conf: list[float], body: Solid, grasp: np.ndarray, g: Any, step: int, verb: str
    ) -> None:
        hand = self.robot.forward(np.asarray(conf, float)[None], self.scene.base)[GRASP_FRAME][0]
        want = body.pose @ grasp
        off = float(np.linalg.norm(hand[:3, 3] - want[:3, 3]))
        turn = spatial.rotation_angle(hand, want)
        if off > tolerances.GRASP_POSITION or turn > tolerances.GRASP_ANGLE:
            self.issue(
                act,
                "grasp",
                f"at the {verb} waypoint the hand is {off * 1000:.1f} mm and {turn:.3f} rad "
                f"from grasp {_grasp_name(g)} of {body.name}",
                step,
                ("the hand", body.name),
            )

    def _pick(self, act: ActionInfo) -> bool:
        v = act.values
        body_name, g = v["b"], v["g"]
        if body_name not in self.bodies:
            raise PlanFormatError(f"unknown body {body_name!r}; the scene has {sorted(self.bodies)}")
        body = self.bodies[body_name]
        grasp = _grasp_matrix(g)
        traj = self._trajectory(act)
        if traj is None:
            return False
        gi = self._grasp_index(act, traj)
        if gi is None:
            return False
        if self.held is not None:
            self.issue(
                act,
                "held",
                f"picks {body_name} but the hand already holds {self.held[0]}",
                0,
                ("the hand", self.held[0]),
            )
        pose = spatial.from_pose4(_pose4(v["p"]))
        off = float(np.linalg.norm(pose[:3, 3] - body.pose[:3, 3]))
        if (
            off > tolerances.POSE
            or abs(spatial.wrap(spatial.yaw_of(pose) - spatial.yaw_of(body.pose))) > tolerances.POSE_ANGLE
        ):
            self.issue(
                act,
                "grasp",
                f"{body_name} is not at the pose it is picked from ({off * 1000:.1f} mm away)",
                0,
                ("the hand", body_name),
            )
        if self.scene.family == "regrasp":
            seen = self.detected.get(body_name)
            if seen is None or float(np.linalg.norm(seen[:3, 3] - body.pose[:3, 3])) > tolerances.POSE:
                camera = self.scene.camera.name if self.scene.camera else "camera"
                self.issue(
                    act,
                    "order",
                    f"{body_name} is picked before {camera} detected it where it stands",
                    0,
                    (camera, body_name),
                )
        self._grasp_inside(act, body, grasp, g)
        approach = interpolate(traj[: gi + 1], self.step)
        grip = Grip(body, grasp)
        self.hit(act, self.sweeper.sweep(approach, self.obstacles(body_name), target=grip))
        self._hand_at_grasp(act, traj[gi], body, grasp, g, len(approach) - 1, "grasp")
        self.held = (body_name, grasp, g)
        self.detected.pop(body_name, None)
        retreat = interpolate(traj[gi:], self.step)
        self.hit(
            act, self.sweeper.sweep(retreat, self.obstacles(body_name), held=grip, offset=len(approach) - 1)
        )
        last = len(approach) + len(retreat) - 2
        self._check_values(act, "q" if "q" in v else "bq", traj[0], 0, "first waypoint")
        self._check_values(act, "q" if "q" in v else "bq", traj[-1], last, "last waypoint")
        self.conf = np.asarray(traj[-1], float)
        self._carry(grip, traj[-1])
        return True

    def _grasp_inside(self, act: ActionInfo, body: Solid, grasp: np.ndarray, g: Any) -> None:
        """The grasp frame must lie within the body (the fingers close on it, not on the air beside it)."""
        half = np.asarray(body.size) / 2
        if body.shape == "cylinder":
            out = max(float(np.hypot(grasp[0, 3], grasp[1, 3]) - half[0]), float(abs(grasp[2, 3]) - half[2]))
        else:
            out = float(np.max(np.abs(grasp[:3, 3]) - half))
        if out > tolerances.GRASP_POSITION:
            self.issue(
                act,
                "grasp",
                f"grasp {_grasp_name(g)} puts the grasp frame {out * 1000:.1f} mm outside {body.name}",
                0,
                ("the hand", body.name),
            )

    def _place(self, act: ActionInfo) -> bool:
        v = act.values
        body_name, g = v["b"], v["g"]
        if body_name not in self.bodies:
            raise PlanFormatError(f"unknown body {body_name!r}; the scene has {sorted(self.bodies)}")
        traj = self._trajectory(act)
        if traj is None:
            return False
        gi = self._grasp_index(act, traj)
        if gi is None:
            return False
        grip = self._holding(act, body_name, g)
        if grip is None:  # nothing in the hand: check the motion with the body where the plan puts it
            grip = Grip(self.bodies[body_name], _grasp_matrix(g))
        body = grip.solid
        approach = interpolate(traj[: gi + 1], self.step)
        self.hit(act, self.sweeper.sweep(approach, self.obstacles(body_name), held=grip))
        release = len(approach) - 1
        hand = self.robot.forward(np.asarray(traj[gi], float)[None], self.scene.base)[GRASP_FRAME][0]
        actual = hand @ grip.body_from_hand
        declared = spatial.from_pose4(_pose4(v["p"]))
        off = float(np.linalg.norm(actual[:3, 3] - declared[:3, 3]))
        turn = spatial.rotation_angle(actual, declared)
        if off > tolerances.GRASP_POSITION or turn > tolerances.GRASP_ANGLE:
            self.issue(
                act,
                "grasp",
                f"the hand releases {body_name} {off * 1000:.1f} mm and {turn:.3f} rad from "
                "the pose the plan places it at",
                release,
                ("the hand", body_name),
            )
        if spatial.tilt_of(actual) > tolerances.UPRIGHT:
            self.issue(
                act,
                "placement",
                f"{body_name} is released tilted by {spatial.tilt_of(actual):.3f} rad",
                release,
                (body_name, "the vertical"),
            )
        body.place(declared)
        region, why, near = resting_region(self.scene, body, declared)
        if region is None:
            self.issue(
                act,
                "placement",
                f"{body_name} is released at {np.round(declared[:3, 3], 3).tolist()} "
                f"resting on no region: it {why}",
                release,
                (body_name, near),
            )
        for other in self.obstacles(body_name):
            depth = penetration(body.obj, other.obj)
            if depth > tolerances.OVERLAP:
                self.issue(
                    act,
                    "placement",
                    f"{body_name} is placed overlapping {other.name} ({depth * 1000:.1f} mm)",
                    release,
                    (body_name, other.name),
                )
        self.held = None
        retreat = interpolate(traj[gi:], self.step)
        self.hit(act, self.sweeper.sweep(retreat, self.obstacles(body_name), target=grip, offset=release))
        last = len(approach) + len(retreat) - 2
        self._check_values(act, "q" if "q" in v else "bq", traj[0], 0, "first waypoint")
        self._check_values(act, "q" if "q" in v else "bq", traj[-1], last, "last waypoint")
        self.conf = np.asarray(traj[-1], float)
        return True

    def _on(self, body: str, region: str) -> tuple[bool, str]:
        if self.held is not None and self.held[0] == body:
            return False, f"{body} is in the hand"
        if region not in self.scene.regions:
            return False, f"unknown region {region!r}"
        r = self.scene.regions[region]
        solid = self.bodies[body]
        gap = support_gap(solid, solid.pose, self.scene.surfaces[r.surface])
        out = footprint_inside(solid, solid.pose, r, tolerances.SUPPORT)
        if abs(gap) > tolerances.SUPPORT:
            return False, f"{body} is {gap * 1000:+.1f} mm from the top of {r.surface}"
        if out > 0:
            return False, f"{body} reaches {(out + tolerances.SUPPORT) * 1000:.1f} mm outside {region}"
        return True, ""

    def _clean_cook(self, act: ActionInfo, body: str, region: str) -> None:
        kind = "sink" if act.name == "clean" else "stove"
        if kind not in region:
            self.issue(
                act, "order", f"{act.name} needs a {kind} region, {region!r} is not one", 0, (body, region)
            )
        ok, why = self._on(body, region)
        if not ok:
            self.issue(act, "order", f"{body} is not on {region}: {why}", 0, (body, region))
        if act.name == "cook" and body not in self.cleaned:
            self.issue(act, "order", f"{body} is cooked on {region} before it was cleaned", 0, (body, region))
        (self.cleaned if act.name == "clean" else self.cooked).add(body)

    def _detect(self, act: ActionInfo, body: str, p: Any) -> None:
        camera = self.scene.camera
        solid = self.bodies[body]
        cam = str(act.values.get("c"))
        if camera is None:
            self.issue(act, "visibility", "the scene has no camera to detect with", 0, (cam, body))
            return
        pose = spatial.from_pose4(_pose4(p))
        if float(np.linalg.norm(pose[:3, 3] - solid.pose[:3, 3])) > tolerances.POSE or (
            self.held is not None and self.held[0] == body
        ):
            self.issue(
                act, "visibility", f"{body} is not at the pose it is detected at", 0, (camera.name, body)
            )
            return
        held = self.held[0] if self.held is not None else None
        seen, why = visible(camera, solid, [s for s in self.obstacles(body) if s.name != held])
        if not seen:
            self.issue(act, "visibility", f"{body} is not visible: {why}", 0, (camera.name, body))
            return
        self.detected[body] = solid.pose.copy()

    def _check_goal(self) -> None:
        last = self.plan.actions[-1] if self.plan.actions else None
        where = f"goal, after action {last.index} {last.name}" if last else "goal, with no actions"
        for atom in self.scene.goal:
            pred, args = atom[0], atom[1:]
            why = ""
            if pred == "On" and len(args) == 2 and args[0] in self.bodies:
                ok, why = self._on(args[0], args[1])
            elif pred == "Cooked" and args:
                ok = args[0] in self.cooked
            elif pred == "Cleaned" and args:
                ok = args[0] in self.cleaned
            elif pred == "Holding" and args:
                ok = self.held is not None and self.held[0] == args[0]
            else:
                self.issue(None, "goal", f"cannot check goal atom {atom}", where=where)
                continue
            if not ok:
                self.issue(
                    None,
                    "goal",
                    f"{atom} does not hold at the end of the plan" + (f": {why}" if why else ""),
                    objects=tuple(args),
                    where=where,
                )


def _pose4(p: Any) -> list[float]:
    if not isinstance(p, list | tuple) or len(p) != 4:
        raise PlanFormatError(f"a pose is [x, y, z, yaw], got {p!r}"[:200])
    return [float(x) for x in p]
