"""The exact upright-box overlap that backs up Bullet for the mobile base's platform (its corners)."""

from __future__ import annotations

import math

import pytest

from domains.pybullet.footprint import UprightBox, penetration
from domains.pybullet.world import World
from domains.registry import make_scene


def test_axis_aligned_boxes_overlap_by_the_smallest_axis() -> None:
    a = UprightBox(0, 0, 0, 0.5, 0.5, 0, 1)
    assert penetration(a, UprightBox(0.9, 0, 0, 0.5, 0.5, 0, 1)) == pytest.approx(0.1)
    assert penetration(a, UprightBox(0.9, 0.95, 0, 0.5, 0.5, 0, 1)) == pytest.approx(0.05)
    assert penetration(a, UprightBox(0, 0, 0, 0.5, 0.5, 0.98, 2)) == pytest.approx(0.02)  # z decides
    assert penetration(a, UprightBox(1.2, 0, 0, 0.5, 0.5, 0, 1)) < 0
    assert penetration(a, UprightBox(0, 0, 0, 0.5, 0.5, 1.5, 2)) < 0


def test_a_turned_corner_in_a_face() -> None:
    # a unit square turned 45 degrees: its corner reaches sqrt(0.5) from its centre along x
    corner = math.sqrt(0.5)
    a = UprightBox(0, 0, math.pi / 4, 0.5, 0.5, 0, 1)
    assert penetration(a, UprightBox(corner + 0.5 - 0.002, 0, 0, 0.5, 0.5, 0, 1)) == pytest.approx(0.002)
    assert penetration(a, UprightBox(corner + 0.5 + 0.002, 0, 0, 0.5, 0.5, 0, 1)) < 0


def test_the_platform_corner_bullet_under_reports_is_a_collision() -> None:
    # cook-7 seed 6, a base path's state the validator rejected (exact depth 1.34 mm; Bullet's contact
    # points said 0.05 mm, its closest points 0.99 mm, both under the planner's 0.5-1 mm margins)
    scene = make_scene("cook", 7, seed=6)
    world = World(scene)
    try:
        arm = list(world.initial_conf()[3:])
        world.set_conf([0.56165242, 0.6534341, -1.10678606, *arm])
        assert world.collision() == "robot link -1 collides with sink_counter"
        world.set_conf([0.55824726, 0.6434514, -1.10640397, *arm])  # the next state, 6 mm clear
        assert world.collision() is None
    finally:
        world.close()
