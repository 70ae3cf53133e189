"""Seeded cook instances (paper Fig. 4): bodies start on the table; each must be cleaned on the sink,
then cooked on the stove, which is tight (its side grows only 3 cm per body). The three counters stand
around the mobile Panda's start so the base must drive between them.
"""

from __future__ import annotations

import math

import numpy as np

from domains.families import FAMILIES
from domains.scene import Body, Camera, Floor, Region, Robot, Scene, Surface, validate_scene

COUNTER_H = 0.4
BODY = (0.045, 0.045, 0.07)
SPACING = 0.1  # minimum centre distance of the bodies on the table
COLORS = [
    (0.1, 0.8, 0.1, 1),
    (0.85, 0.1, 0.1, 1),
    (0.1, 0.2, 0.85, 1),
    (0.9, 0.7, 0.1, 1),
    (0.7, 0.2, 0.8, 1),
    (0.1, 0.8, 0.8, 1),
    (0.95, 0.45, 0.1, 1),
    (0.5, 0.35, 0.2, 1),
]


def _spread(table: Region, bodies: int, rng: np.random.Generator, tries: int = 200) -> list[Body]:
    """Bodies at random spots of the table at least SPACING apart; a jammed attempt (random sequential
    packing stalls around 7 of these on the table) starts over, with the same generator."""
    for _ in range(100):
        spots: list[tuple[float, float]] = []
        for _ in range(tries):
            x = table.center[0] + rng.uniform(-(table.size[0] - 0.07) / 2, (table.size[0] - 0.07) / 2)
            y = table.center[1] + rng.uniform(-(table.size[1] - 0.07) / 2, (table.size[1] - 0.07) / 2)
            if all(math.dist((x, y), s) >= SPACING for s in spots):
                spots.append((x, y))
                if len(spots) == bodies:
                    return [
                        Body(
                            name=f"body{i + 1}",
                            size=BODY,
                            pose=(x, y, COUNTER_H + BODY[2] / 2, 0.0),
                            color=COLORS[i],
                        )
                        for i, (x, y) in enumerate(spots)
                    ]
    raise ValueError(f"could not spread {bodies} bodies on the table")


def stove_side(bodies: int) -> float:
    return 0.08 + 0.03 * bodies


def generate(bodies: int = 2, seed: int = 0) -> Scene:
    fam = FAMILIES["cook"]
    if not fam.min_bodies <= bodies <= fam.max_bodies:
        raise ValueError(f"cook has {fam.min_bodies}-{fam.max_bodies} bodies, not {bodies}")
    rng = np.random.default_rng(seed)
    table = (1.0 + rng.uniform(-0.05, 0.05), rng.uniform(-0.1, 0.1))
    sink = (rng.uniform(-0.1, 0.1), 1.0 + rng.uniform(-0.05, 0.05))
    stove = (rng.uniform(-0.1, 0.1), -1.0 + rng.uniform(-0.05, 0.05))
    side = stove_side(bodies)
    surfaces = [
        Surface(
            name="table_counter",
            size=(0.4, 0.7, COUNTER_H),
            pose=(*table, COUNTER_H / 2, 0.0),
            color=(0.7, 0.55, 0.4, 1),
        ),
        Surface(
            name="sink_counter",
            size=(0.6, 0.4, COUNTER_H),
            pose=(*sink, COUNTER_H / 2, 0.0),
            color=(0.5, 0.6, 0.8, 1),
        ),
        Surface(
            name="stove_counter",
            size=(0.6, 0.4, COUNTER_H),
            pose=(*stove, COUNTER_H / 2, 0.0),
            color=(0.35, 0.35, 0.35, 1),
        ),
    ]
    regions = [
        Region(name="table", surface="table_counter", center=(table[0] - 0.05, table[1]), size=(0.25, 0.6)),
        Region(name="sink", surface="sink_counter", center=(sink[0], sink[1] - 0.05), size=(0.3, 0.25)),
        Region(
            name="stove",
            surface="stove_counter",
            center=(stove[0], stove[1] + 0.2 - 0.03 - side / 2),
            size=(side, side),
        ),
    ]
    objs = _spread(regions[0], bodies, rng)
    scene = Scene(
        family="cook",
        name=f"cook-{bodies}-seed{seed}",
        bodies=objs,
        surfaces=surfaces,
        regions=regions,
        robot=Robot(kind="mobile_panda", base=(0.0, 0.0, 0.0, 0.0)),
        camera=Camera(position=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0)),
        floor=Floor(z=0.0),  # the plane the robot stands on: no link may reach below it
        goal=[["Cooked", b.name] for b in objs],
        objects=[b.name for b in objs] + ["table", "sink", "stove"],
    )
    validate_scene(scene)
    return scene
