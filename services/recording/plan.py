"""A plan file turned into animation frames: link poses, held-body poses and action start times.

Pure numpy plus :class:`~services.recording.robot.Kinematics`; no Rerun here, so the frame maths can be
tested on its own. Trajectories are waypoint lists (often a few waypoints after shortcutting); they are
densified so that no joint moves more than ``step`` radians (base: ``step`` metres) between frames, and
played at ``speed`` units per second. The held body follows the grasp frame: ``move_holding`` and
``move_base_holding`` hold ``b`` throughout, ``pick`` from its ``grasp_index`` on, ``place`` up to it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from services.recording.robot import Kinematics, quat_conj, quat_mul, quat_rotate, yaw_quat

HOLDING_ACTIONS = ("move_holding", "move_base_holding")
PAUSE_S = 0.5  # how long an action without a trajectory (clean, cook, detect-body) stays on screen


@dataclass
class BodyTrack:
    times: list[float] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    quats: list[np.ndarray] = field(default_factory=list)


@dataclass
class PlanAnimation:
    link_names: list[str]
    times: np.ndarray  # (F,) seconds on the plan timeline
    link_positions: np.ndarray  # (F, L, 3)
    link_quats: np.ndarray  # (F, L, 4) xyzw
    confs: np.ndarray  # (F, dof)
    bodies: dict[str, BodyTrack]
    actions: list[tuple[float, str]]  # (start time, "i: name(args)")
    duration: float


def densify(path: np.ndarray, step: float, mobile: bool) -> list[np.ndarray]:
    """Waypoints -> frames (the first waypoint included) with at most ``step`` change per frame."""
    frames = [path[0]]
    for a, b in itertools.pairwise(path):
        d = np.abs(b - a)
        if mobile:
            d = np.concatenate([[math.hypot(*(b[:2] - a[:2]))], d[2:]])
        n = max(1, math.ceil(float(d.max(initial=0.0)) / step))
        for k in range(1, n + 1):
            frames.append(a + (b - a) * (k / n))
    return frames


def _held_window(action: dict[str, Any], n_waypoints: int) -> tuple[int, int] | None:
    """Waypoint index range [lo, hi] during which ``values['b']`` is in the hand, or None."""
    name = action.get("name", "")
    values = action.get("values") or {}
    if "b" not in values or "g" not in values:
        return None
    gi = action.get("grasp_index")
    gi = n_waypoints // 2 if gi is None else int(gi)
    if name in HOLDING_ACTIONS:
        return 0, n_waypoints - 1
    if name == "pick":
        return gi, n_waypoints - 1
    if name == "place":
        return 0, gi
    return None


def _grasp_tf(g: Any) -> tuple[np.ndarray, np.ndarray] | None:
    tf = g.get("tf") if isinstance(g, dict) else None
    if tf is None or len(tf) != 7:
        return None
    return np.asarray(tf[:3], float), np.asarray(tf[3:], float)


def _action_text(i: int, action: dict[str, Any]) -> str:
    """``"3: place(body1, #p2, ...)"`` from the symbolic arguments (a domain package's ``symbols``, the
    families' ``args``); without them, the values that are object names (``body1``, ``sink``)."""
    names = (
        action.get("symbols")
        or action.get("args")
        or [v for v in (action.get("values") or {}).values() if isinstance(v, str)]
    )
    return f"{i}: {action.get('name', '?')}({', '.join(map(str, names))})"


def step_index(times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """For each time in ``at``, the index of the frame shown then: the last of ``times`` (sorted) at or
    before it, as the viewer's latest-at query picks it (0 before the first frame)."""
    idx = np.searchsorted(np.asarray(times, float), np.asarray(at, float), side="right") - 1
    return np.clip(idx, 0, max(0, len(times) - 1))


def replacement_grid(new_times: np.ndarray, old_times: np.ndarray | None) -> np.ndarray:
    """The times to log a new animation at so that it fully replaces an older one on the same timeline:
    its own frames plus every older frame time (where the older rows would otherwise still win the
    latest-at query). At equal times the newer row wins, so re-logging the new value there hides the old."""
    new_times = np.asarray(new_times, float)
    if old_times is None or len(old_times) == 0:
        return new_times
    return np.union1d(new_times, np.asarray(old_times, float))


def animate(
    plan: dict[str, Any], kin: Kinematics, q0: list[float], *, step: float = 0.05, speed: float = 1.0
) -> PlanAnimation:
    """Frames of every action's trajectory, in order; ``q0`` is the configuration before the plan."""
    scene = plan.get("scene") or {}
    pose: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for b in scene.get("bodies", []):
        x, y, z, yaw = b["pose"]
        pose[b["name"]] = (np.array([x, y, z], float), yaw_quat(yaw))
    bodies: dict[str, BodyTrack] = {}
    times: list[float] = [0.0]
    confs: list[np.ndarray] = [np.asarray(q0, float)]
    held_frames: list[tuple[int, str, Any]] = []  # (frame index, body, grasp tf or hand-relative pose)
    actions: list[tuple[float, str]] = []
    t = 0.0
    for i, action in enumerate(plan.get("actions", [])):
        actions.append((t, _action_text(i, action)))
        traj = action.get("trajectory")
        if not traj:
            t += PAUSE_S
            times.append(t)
            confs.append(confs[-1])
            continue
        path = np.asarray(traj, float)
        if path.ndim != 2 or path.shape[1] != kin.dof:
            raise ValueError(
                f"action {i} ({action.get('name')}): trajectory waypoints must have {kin.dof} values, "
                f"got shape {path.shape}"
            )
        window = _held_window(action, len(path))
        body = (action.get("values") or {}).get("b")
        grasp = _grasp_tf((action.get("values") or {}).get("g"))
        # each frame sits at waypoint coordinate c = w + s (segment w, fraction s); it is in the hand when
        # both waypoints around it are inside the held window
        coords: list[tuple[float, np.ndarray]] = []
        if np.abs(path[0] - confs[-1]).max(initial=0.0) > 1e-9:
            coords.append((0.0, path[0]))
        for w, (a, b) in enumerate(itertools.pairwise(path)):
            dense = densify(np.stack([a, b]), step, kin.mobile)[1:]
            coords.extend((w + (k + 1) / len(dense), q) for k, q in enumerate(dense))
        for c, q in coords:
            t += max(float(np.abs(q - confs[-1]).max(initial=0.0)) / speed, 1e-3)
            times.append(t)
            confs.append(q)
            if (
                window is not None
                and body in pose
                and window[0] <= math.floor(c)
                and math.ceil(c) <= window[1]
            ):
                held_frames.append((len(confs) - 1, body, grasp))
        if len(path) == 1:
            t += PAUSE_S
            times.append(t)
            confs.append(path[0])
    conf_arr = np.stack(confs)
    names, positions, quats = kin.link_poses_batch(conf_arr)
    g_idx = kin.grasp_index
    # runs of consecutive frames that hold one body with one grasp, each done as one batch
    runs: list[list[tuple[int, str, Any]]] = []
    for item in held_frames:
        last = runs[-1][-1] if runs else None
        if last is not None and last[0] == item[0] - 1 and last[1] == item[1] and last[2] is item[2]:
            runs[-1].append(item)
        else:
            runs.append([item])
    for run in runs:
        frames = np.array([f for f, _, _ in run])
        body, grasp = run[0][1], run[0][2]
        hand_p, hand_q = positions[frames, g_idx], quats[frames, g_idx]
        if grasp is None:  # no grasp transform in the plan file: keep the pose relative to the hand
            bp0, bq0 = pose[body]
            inv = quat_conj(hand_q[0])
            rel_p, rel_q = quat_rotate(inv, bp0 - hand_p[0]), quat_mul(inv, bq0)
        else:  # body = hand * inverse(grasp)
            gp, gq = grasp
            rel_q = quat_conj(gq)
            rel_p = quat_rotate(rel_q, -gp)
        bp = hand_p + quat_rotate(hand_q, np.broadcast_to(rel_p, hand_p.shape))
        bq = quat_mul(hand_q, np.broadcast_to(rel_q, hand_q.shape))
        pose[body] = (bp[-1], bq[-1])
        track = bodies.setdefault(body, BodyTrack())
        track.times.extend(float(times[f]) for f in frames)
        track.positions.extend(bp)
        track.quats.extend(bq)
    return PlanAnimation(list(names), np.asarray(times), positions, quats, conf_arr, bodies, actions, t)
