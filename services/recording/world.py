"""Logging the scene and the robot: static geometry once, moving poses as columns.

Every moving thing (a body, a robot link) is an entity whose ``Transform3D`` is its world pose, with
its geometry in a child entity (static). Surfaces and regions are static boxes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from domains.panda import PLATFORM, start_conf
from services.recording import paths
from services.recording.meshes import load_mesh
from services.recording.robot import link_visuals, panda_urdf, yaw_quat

if TYPE_CHECKING:
    from services.recording.plan import PlanAnimation
    from services.recording.robot import Kinematics


def start_conf_of(scene: dict[str, Any]) -> list[float]:
    """The robot's configuration before the plan, where the worlds start the scene's robot."""
    robot = scene.get("robot") or {}
    return [float(v) for v in start_conf(robot.get("kind", "panda"), robot.get("base", (0, 0, 0, 0)))]


def rgb(color: Any) -> list[int]:
    """[r, g, b, a] in 0..1 (the scene's convention) -> 0..255 ints."""
    c = list(color) if color is not None else [0.6, 0.6, 0.6, 1.0]
    c = (c + [1.0] * 4)[:4]
    return [round(max(0.0, min(1.0, float(v))) * 255) for v in c]


def _pose(pose: Any) -> tuple[list[float], list[float]]:
    x, y, z, yaw = (float(v) for v in pose)
    return [x, y, z], yaw_quat(yaw).tolist()


def log_world(rec: rr.RecordingStream, scene: dict[str, Any]) -> None:
    rec.log(paths.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    surfaces = {s["name"]: s for s in scene.get("surfaces", [])}
    for s in surfaces.values():
        center, quat = _pose(s["pose"])
        rec.log(
            paths.surface(s["name"]),
            rr.Boxes3D(
                half_sizes=[[v / 2 for v in s["size"]]],
                centers=[center],
                quaternions=[quat],
                colors=[rgb(s.get("color"))],
                fill_mode="solid",
                labels=[s["name"]],
                show_labels=False,
            ),
            static=True,
        )
    for r in scene.get("regions", []):
        surf = surfaces.get(r.get("surface"))
        top = surf["pose"][2] + surf["size"][2] / 2 if surf else 0.0
        color = rgb(r.get("color"))
        color[3] = min(color[3], 140)  # translucent: the surface shows through
        rec.log(
            paths.region(r["name"]),
            rr.Boxes3D(
                half_sizes=[[r["size"][0] / 2, r["size"][1] / 2, 0.002]],
                centers=[[r["center"][0], r["center"][1], top + 0.002]],
                colors=[color],
                fill_mode="solid",
                labels=[r["name"]],
            ),
            static=True,
        )
    zero = [
        rr.TimeColumn(paths.PLAN, duration=[0.0]),
        rr.TimeColumn(paths.SEARCH_TIME, duration=[0.0]),
        rr.TimeColumn(paths.ITERATION, sequence=[0]),
    ]
    for b in scene.get("bodies", []):
        center, quat = _pose(b["pose"])
        rec.send_columns(
            paths.body(b["name"]),
            indexes=zero,
            columns=rr.Transform3D.columns(translation=[center], quaternion=[quat]),
        )
        size = [float(v) for v in b["size"]]
        geometry = paths.body_geometry(b["name"])
        if b.get("shape", "box") == "cylinder":
            rec.log(
                geometry,
                rr.Cylinders3D(
                    lengths=[size[2]],
                    radii=[size[0] / 2],
                    colors=[rgb(b.get("color"))],
                    fill_mode="solid",
                    labels=[b["name"]],
                ),
                static=True,
            )
        else:
            rec.log(
                geometry,
                rr.Boxes3D(
                    half_sizes=[[v / 2 for v in size]],
                    colors=[rgb(b.get("color"))],
                    fill_mode="solid",
                    labels=[b["name"]],
                ),
                static=True,
            )
    cam = scene.get("camera")
    if cam:
        rec.log(
            paths.CAMERA,
            rr.Points3D(
                [cam["position"]], radii=[0.02], colors=[[40, 40, 40]], labels=[cam.get("name", "camera")]
            ),
            static=True,
        )
        rec.log(
            paths.CAMERA_VIEW,
            rr.Arrows3D(
                origins=[cam["position"]], vectors=[np.subtract(cam["target"], cam["position"]) * 0.3]
            ),
            static=True,
        )


def log_robot_meshes(rec: rr.RecordingStream, scene: dict[str, Any]) -> None:
    """The Panda's visual meshes under each link entity (static), and the mobile platform's box."""
    robot = scene.get("robot") or {}
    for link_name, visuals in link_visuals(panda_urdf()).items():
        for i, v in enumerate(visuals):
            mesh = load_mesh(v.mesh)
            entity = paths.link_visual(link_name, i)
            rec.log(
                entity,
                rr.Transform3D(translation=v.xyz, quaternion=rr.Quaternion(xyzw=v.quat), scale=v.scale),
                static=True,
            )
            rec.log(
                entity,
                rr.Mesh3D(
                    vertex_positions=mesh.positions,
                    triangle_indices=mesh.triangles,
                    vertex_normals=mesh.normals,
                    vertex_colors=mesh.colors,
                ),
                static=True,
            )
    if robot.get("kind") == "mobile_panda":
        rec.log(
            paths.link_geometry(paths.PLATFORM),
            rr.Boxes3D(half_sizes=[[v / 2 for v in PLATFORM]], colors=[[90, 90, 100]], fill_mode="solid"),
            static=True,
        )


def robot_pose_columns(
    rec: rr.RecordingStream,
    kin: Kinematics,
    anim: PlanAnimation,
    times: np.ndarray | None = None,
    frames: np.ndarray | None = None,
) -> None:
    """One ``Transform3D`` per link per frame, sent as one column batch per link (cheap to log).

    ``times`` and ``frames`` (same length) log frame ``frames[i]`` at ``times[i]`` instead of each frame at
    its own time: how a newer plan overwrites the rows of an older one (see ``plan.replacement_grid``)."""
    if times is None or frames is None:
        times, frames = anim.times, np.arange(len(anim.times))
    index = [rr.TimeColumn(paths.PLAN, duration=times)]
    for i, name in enumerate(anim.link_names):
        rec.send_columns(
            paths.link(name),
            indexes=index,
            columns=rr.Transform3D.columns(
                translation=anim.link_positions[frames, i], quaternion=anim.link_quats[frames, i]
            ),
        )
    if kin.mobile:
        poses = [kin.platform_pose(q) for q in anim.confs[frames]]
        rec.send_columns(
            paths.link(paths.PLATFORM),
            indexes=index,
            columns=rr.Transform3D.columns(
                translation=np.stack([p for p, _ in poses]), quaternion=np.stack([q for _, q in poses])
            ),
        )
