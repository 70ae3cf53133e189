"""The planar broad phase answers what a per-pair separating-axis test, written here on its own, does:
the circumscribed-circle shortcut and the gathered columns keep every pair that test finds near, in the
same order."""

from __future__ import annotations

import math

import numpy as np

from domains.panda import TUCK
from domains.pybullet.broadphase import MARGIN
from domains.pybullet.planar import PlanarPhase
from domains.pybullet.validity import BASE_COLUMNS, Validity
from domains.pybullet.world import World
from domains.registry import make_model, make_scene


def _per_pair(phase: PlanarPhase, confs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (state, pair) whose upright boxes are within the margin, by the four edge normals, each
    pair tested on its own (no prefilter, no circumscribed-circle shortcut)."""
    states, pairs = [], []
    for n, (x, y, t) in enumerate(confs[:, :3].tolist()):
        for e, o, k in phase._rows.tolist():
            cx, cy, ahx, ahy = phase.elements[e, :4]
            bx, by, yb, bhx, bhy = phase.obstacles[o, :5]
            ax, ay = x + math.cos(t) * cx - math.sin(t) * cy, y + math.sin(t) * cx + math.cos(t) * cy
            gap = -math.inf
            for yaw in (t, yb):  # the edge normals of both boxes
                for axis in (yaw, yaw + math.pi / 2):
                    ux, uy = math.cos(axis), math.sin(axis)
                    ra = ahx * abs(ux * math.cos(t) + uy * math.sin(t))
                    ra += ahy * abs(-ux * math.sin(t) + uy * math.cos(t))
                    rb = bhx * abs(ux * math.cos(yb) + uy * math.sin(yb))
                    rb += bhy * abs(-ux * math.sin(yb) + uy * math.cos(yb))
                    gap = max(gap, abs((bx - ax) * ux + (by - ay) * uy) - ra - rb)
            if gap <= MARGIN - 1e-9 or (gap <= MARGIN + 1e-9 and _near_in_phase(phase, confs[n], k)):
                states.append(n)
                pairs.append(k)
    return np.array(states, int), np.array(pairs, int)


def _near_in_phase(phase: PlanarPhase, conf: np.ndarray, k: int) -> bool:
    """At the margin to rounding: what the phase says of this one state."""
    _free, _i, pk = phase.test(conf[None])
    return bool(np.any(pk == k))


def test_the_planar_phase_finds_what_the_per_pair_test_finds() -> None:
    world = World(make_scene("cook", 4, 3))
    try:
        rng = np.random.default_rng(11)
        model = make_model(world.scene)
        state = model.initial_state()
        body = "body1"
        grasp = next(
            c[0] for c in model.discrete_choices("sample-grasp", [body, state["bodies"][body]], state)
        )
        # random bases, and bases close to the surfaces (where pairs are near)
        spread = [[*rng.uniform(-1.6, 1.6, 2), rng.uniform(-math.pi, math.pi)] for _ in range(400)]
        near = []
        for s in world.scene.surfaces:
            for _ in range(100):
                a = rng.uniform(-math.pi, math.pi)
                r = max(s.size[:2]) / 2 + rng.uniform(0.0, 0.6)
                near.append([s.pose[0] + r * math.cos(a), s.pose[1] + r * math.sin(a), rng.uniform(-3, 3)])
        confs = np.array([[*b, *TUCK] for b in spread + near])
        found = 0
        for held in (None, (body, grasp)):
            world.set_state(state)
            world.attach(*held) if held else world.attach(None)
            phase = Validity(world, BASE_COLUMNS).planar([0, 0, 0, *TUCK])
            free, i, k = phase.test(confs[:, :3])
            want_i, want_k = _per_pair(phase, confs)
            assert i.tolist() == want_i.tolist() and k.tolist() == want_k.tolist()
            assert free.tolist() == [n not in set(want_i.tolist()) for n in range(len(confs))]
            found += len(i)
        assert found > 100  # the scene's surfaces were reached
    finally:
        world.close()
