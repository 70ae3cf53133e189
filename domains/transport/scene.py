"""Seeded transport instances (paper Fig. 1, Fig. 8): the short green target ``body1`` in region1 behind
taller blockers; goal ``(On body1 region2)``.

Blockers stand next to the target on the robot's side (body2), then on its flank (body3), far side
(body4) and other flank (body5), close enough that the hand coming down on body1 hits them (tests check
that each blocker alone makes every top grasp of body1 fail and that moving them makes it succeed); body6
stands diagonally between the robot-side blocker and the flank, in the way of reaching those. Seeds jitter
the whole arrangement and the bodies' yaw a little.
"""

from __future__ import annotations

import math

import numpy as np

from domains.families import FAMILIES
from domains.scene import Body, Camera, Floor, Region, Robot, Scene, Surface, validate_scene

TARGET = (0.05, 0.05, 0.08)
BLOCKER = (0.06, 0.06, 0.22)
GAP = 0.075  # centre distance target-blocker
SLAB = 0.02
COLORS = [
    (0.1, 0.8, 0.1, 1.0),
    (0.85, 0.1, 0.1, 1.0),
    (0.1, 0.2, 0.85, 1.0),
    (0.9, 0.7, 0.1, 1.0),
    (0.7, 0.2, 0.8, 1.0),
    (0.1, 0.8, 0.8, 1.0),
]
# where the blockers stand around the target: (angle from the robot-to-target heading, centre distance)
BLOCKER_SPOTS = ((math.pi, GAP), (math.pi / 2, GAP), (0.0, GAP), (-math.pi / 2, GAP), (3 * math.pi / 4, 0.13))


def generate(bodies: int = 2, seed: int = 0) -> Scene:
    fam = FAMILIES["transport"]
    if not fam.min_bodies <= bodies <= fam.max_bodies:
        raise ValueError(f"transport has {fam.min_bodies}-{fam.max_bodies} bodies, not {bodies}")
    rng = np.random.default_rng(seed)
    r1c = (0.5, 0.3)
    r2c = (0.45, -0.35)
    surfaces = [
        Surface(
            name="table1", size=(0.36, 0.36, SLAB), pose=(*r1c, -SLAB / 2, 0.0), color=(0.7, 0.6, 0.5, 1)
        ),
        Surface(name="table2", size=(0.3, 0.3, SLAB), pose=(*r2c, -SLAB / 2, 0.0), color=(0.6, 0.6, 0.7, 1)),
    ]
    regions = [
        Region(name="region1", surface="table1", center=r1c, size=(0.36, 0.36), color=(0.9, 0.6, 0.6, 1)),
        Region(name="region2", surface="table2", center=r2c, size=(0.3, 0.3), color=(0.6, 0.9, 0.6, 1)),
    ]
    # the target, away from the robot: the blockers go on the robot's side and the flanks
    tx = r1c[0] + 0.03 + rng.uniform(-0.02, 0.02)
    ty = r1c[1] + 0.03 + rng.uniform(-0.02, 0.02)
    heading = math.atan2(ty, tx)  # from the robot base to the target
    objs = [
        Body(
            name="body1",
            size=TARGET,
            pose=(tx, ty, TARGET[2] / 2, float(rng.uniform(-0.2, 0.2))),
            color=COLORS[0],
        )
    ]
    # body2 between robot and target, body3 on the flank away from region2, body4 beyond the target
    for i in range(1, bodies):
        angle, gap = BLOCKER_SPOTS[i - 1]
        a = heading + angle + rng.uniform(-0.1, 0.1)
        x, y = tx + gap * math.cos(a), ty + gap * math.sin(a)
        objs.append(
            Body(
                name=f"body{i + 1}",
                size=BLOCKER,
                pose=(x, y, BLOCKER[2] / 2, float(rng.uniform(-0.2, 0.2))),
                color=COLORS[i],
            )
        )
    scene = Scene(
        family="transport",
        name=f"transport-{bodies}-seed{seed}",
        bodies=objs,
        surfaces=surfaces,
        regions=regions,
        robot=Robot(kind="panda", base=(0.0, 0.0, 0.0, 0.0)),
        camera=Camera(position=(1.2, 0.0, 1.2), target=(0.45, 0.0, 0.0)),
        floor=Floor(z=0.0),  # the plane the robot stands on: no link may reach below it
        goal=[["On", "body1", "region2"]],
        objects=[b.name for b in objs] + ["region1", "region2"],
    )
    validate_scene(scene)
    return scene
