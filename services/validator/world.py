"""The scene's solids as the validator builds them from the plan file: FCL boxes and cylinders, their poses,
and the static facts about them (support on a region, overlap, the lowest point against the floor)."""

from __future__ import annotations

from dataclasses import dataclass

import fcl
import numpy as np

from services.validator import spatial, tolerances
from services.validator.plan import BodyInfo, RegionInfo, SceneInfo, SurfaceInfo

_CONTACT = fcl.CollisionRequest(num_max_contacts=1, enable_contact=True)


@dataclass
class Solid:
    """A body or a surface: geometry in its own frame (centred), its bounding-box corners and its pose."""

    name: str
    kind: str  # "body" | "surface"
    shape: str  # "box" | "cylinder"
    size: tuple[float, float, float]
    geometry: fcl.CollisionGeometry
    corners: np.ndarray  # (8, 3) bounding box corners in the solid's frame
    pose: np.ndarray  # 4x4 world pose (bodies move over the plan)
    obj: fcl.CollisionObject

    def place(self, pose: np.ndarray) -> None:
        self.pose = pose
        self.obj.setTransform(fcl.Transform(pose[:3, :3], pose[:3, 3]))

    def aabb(self, pose: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        t = self.pose if pose is None else pose
        pts = self.corners @ t[:3, :3].T + t[:3, 3]
        return pts.min(axis=0), pts.max(axis=0)

    def lowest(self, poses: np.ndarray) -> np.ndarray:
        """World z of the lowest point for each of (N, 4, 4) poses."""
        h = self.size[2] / 2
        zz = np.abs(poses[:, 2, 2])
        if self.shape == "cylinder":
            r = self.size[0] / 2
            cylinder: np.ndarray = poses[:, 2, 3] - h * zz - r * np.sqrt(np.clip(1 - zz**2, 0, 1))
            return cylinder
        half = np.asarray(self.size) / 2
        box: np.ndarray = poses[:, 2, 3] - np.abs(poses[:, 2, :3]) @ half
        return box


def _corners(size: tuple[float, float, float]) -> np.ndarray:
    h = np.asarray(size, float) / 2
    return np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


def make_body(b: BodyInfo) -> Solid:
    geometry = fcl.Cylinder(b.size[0] / 2, b.size[2]) if b.shape == "cylinder" else fcl.Box(*b.size)
    pose = spatial.from_pose4(b.pose)
    obj = fcl.CollisionObject(geometry, fcl.Transform(pose[:3, :3], pose[:3, 3]))
    return Solid(b.name, "body", b.shape, b.size, geometry, _corners(b.size), pose, obj)


def make_surface(s: SurfaceInfo) -> Solid:
    geometry = fcl.Box(*s.size)
    pose = spatial.from_pose4(s.pose)
    obj = fcl.CollisionObject(geometry, fcl.Transform(pose[:3, :3], pose[:3, 3]))
    return Solid(s.name, "surface", "box", s.size, geometry, _corners(s.size), pose, obj)


def penetration(a: fcl.CollisionObject, b: fcl.CollisionObject) -> float:
    """How deep two objects overlap (0 when apart)."""
    result = fcl.CollisionResult()
    if fcl.collide(a, b, _CONTACT, result) == 0:
        return 0.0
    return max(0.0, float(result.contacts[0].penetration_depth))


def contact(a: fcl.CollisionObject, b: fcl.CollisionObject) -> tuple[float, np.ndarray] | None:
    """(depth, unit normal) of the deepest contact, or None when apart."""
    result = fcl.CollisionResult()
    if fcl.collide(a, b, _CONTACT, result) == 0:
        return None
    c = result.contacts[0]
    return max(0.0, float(c.penetration_depth)), np.asarray(c.normal, float)


def footprint_inside(body: Solid, pose: np.ndarray, region: RegionInfo, tol: float) -> float:
    """How far (m) the body's footprint reaches outside the region's rectangle (<= 0: inside)."""
    cx, cy = region.center
    hx, hy = region.size[0] / 2, region.size[1] / 2
    if body.shape == "cylinder":
        r = body.size[0] / 2
        x, y = float(pose[0, 3]), float(pose[1, 3])
        return max(abs(x - cx) + r - hx, abs(y - cy) + r - hy) - tol
    pts = body.corners @ pose[:3, :3].T + pose[:3, 3]
    return float(max(np.max(np.abs(pts[:, 0] - cx)) - hx, np.max(np.abs(pts[:, 1] - cy)) - hy)) - tol


def support_gap(body: Solid, pose: np.ndarray, surface: SurfaceInfo) -> float:
    """Body bottom minus the surface's top (> 0: floating above it, < 0: sunk into it)."""
    return float(body.lowest(pose[None])[0]) - surface.top


def resting_region(scene: SceneInfo, body: Solid, pose: np.ndarray) -> tuple[str | None, str, str]:
    """(region, "", region) where the body rests at ``pose`` (bottom on the surface's top, footprint inside),
    or (None, why not, the object concerned) for the nearest region: floating above or sunk into its surface,
    or reaching outside it."""
    best: tuple[float, str, str] | None = None
    for r in scene.regions.values():
        surface = scene.surfaces[r.surface]
        gap = support_gap(body, pose, surface)
        out = footprint_inside(body, pose, r, tolerances.SUPPORT)
        if abs(gap) <= tolerances.SUPPORT and out <= 0:
            return r.name, "", r.name
        if out > 0:
            why, near = f"reaches {(out + tolerances.SUPPORT) * 1000:.1f} mm outside region {r.name}", r.name
        elif gap > 0:
            why, near = f"floats {gap * 1000:.1f} mm above {surface.name} (region {r.name})", surface.name
        else:
            why, near = f"is sunk {-gap * 1000:.1f} mm into {surface.name} (region {r.name})", surface.name
        score = max(out, 0.0) + abs(gap)
        if best is None or score < best[0]:
            best = (score, why, near)
    return (None, best[1], best[2]) if best else (None, "finds no region in the scene", "any region")
