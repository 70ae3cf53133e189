"""Seeded regrasp instances (paper Fig. 5): a cuboid stands in a drawer between two fixed blocks, so only
a top grasp reaches it there; it must stand upright on a shelf whose ceiling leaves room only for a side
grasp. The robot regrasps on the free table. A fixed camera above sees the drawer and the table.

Layout, robot at the origin facing +x: drawer at +y, table at -y, shelf straight ahead. Tight blocks on
the body's +-x sides stop the fingers of every side grasp and of the top grasp that closes along x; the
drawer's side walls (+-y) leave the fingers of the top grasp room and stop the left/right approaches.
"""

from __future__ import annotations

import numpy as np

from domains.scene import Body, Camera, Floor, Region, Robot, Scene, Surface, validate_scene

CUBOID = (0.05, 0.05, 0.15)
WOOD = (0.65, 0.5, 0.35, 1.0)
GREY = (0.55, 0.55, 0.6, 1.0)


def _box(name: str, cx: float, cy: float, z0: float, sx: float, sy: float, sz: float, color=WOOD) -> Surface:
    return Surface(name=name, size=(sx, sy, sz), pose=(cx, cy, z0 + sz / 2, 0.0), color=color)


def generate(seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    dx, dy = 0.42 + rng.uniform(-0.02, 0.02), 0.36 + rng.uniform(-0.03, 0.03)  # drawer centre
    floor = 0.05  # drawer floor top
    h = CUBOID[2]
    gap_x = 0.008  # body face to block
    bw = 0.04  # block thickness (x)
    wall_y = 0.075  # body centre to the inner face of a side wall
    surfaces = [
        _box("drawer_floor", dx, dy, 0.0, 0.24, 0.22, floor),
        _box("block_front", dx - CUBOID[0] / 2 - gap_x - bw / 2, dy, floor, bw, 0.12, h, GREY),
        _box("block_back", dx + CUBOID[0] / 2 + gap_x + bw / 2, dy, floor, bw, 0.12, h, GREY),
        _box("drawer_wall_left", dx, dy + wall_y + 0.01, floor, 0.24, 0.02, h - 0.02),
        _box("drawer_wall_right", dx, dy - wall_y - 0.01, floor, 0.24, 0.02, h - 0.02),
    ]
    tx, ty = 0.45 + rng.uniform(-0.02, 0.02), -0.38 + rng.uniform(-0.02, 0.02)
    surfaces.append(_box("table_top", tx, ty, 0.0, 0.26, 0.22, 0.1))
    sx, sy = 0.62, rng.uniform(-0.05, 0.05)
    board_top = 0.25
    ceiling = board_top + h + 0.035
    surfaces += [
        _box("shelf_board", sx, sy, board_top - 0.02, 0.16, 0.36, 0.02),
        _box("shelf_ceiling", sx, sy, ceiling, 0.16, 0.36, 0.02),
        _box("shelf_back", sx + 0.09, sy, board_top - 0.02, 0.02, 0.36, ceiling - board_top + 0.04),
    ]
    regions = [
        Region(name="drawer", surface="drawer_floor", center=(dx, dy), size=(0.1, 0.1)),
        Region(name="table", surface="table_top", center=(tx, ty), size=(0.2, 0.16)),
        Region(name="shelf", surface="shelf_board", center=(sx - 0.01, sy), size=(0.1, 0.3)),
    ]
    body = Body(name="body1", size=CUBOID, pose=(dx, dy, floor + h / 2, 0.0), color=(0.1, 0.8, 0.1, 1.0))
    scene = Scene(
        family="regrasp",
        name=f"regrasp-seed{seed}",
        bodies=[body],
        surfaces=surfaces,
        regions=regions,
        robot=Robot(kind="panda", base=(0.0, 0.0, 0.0, 0.0)),
        camera=Camera(name="camera", position=(0.45, 0.0, 1.4), target=(0.45, 0.0, 0.0)),
        floor=Floor(z=0.0),  # the plane the robot stands on: no link may reach below it
        goal=[["On", "body1", "shelf"]],
        objects=["body1", "drawer", "table", "shelf", "camera"],
    )
    validate_scene(scene)
    return scene
