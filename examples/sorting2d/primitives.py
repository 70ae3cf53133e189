"""sorting2d's geometry in numpy, the way a PDDLStream example's primitives.py holds it.

A parcel is a box of its own width and ``PARCEL_HEIGHT`` standing on the floor (y = 0); its pose is the
centre of its bottom edge, ``np.array([x, 0])``. A bin is an interval ``(lo, hi)`` of the floor. The crane's
configuration is the position of its hook, ``np.array([x, y])``; it holds a parcel by one of three hooks
on the parcel's top (left, middle, right), so the configuration for a pose and a hook is their sum. It
travels up to ``CARRY_Y``, along the rail and down, and only within the rail's ends.
"""

from collections import namedtuple

import numpy as np

PARCEL_HEIGHT = 1.0
HOOK_DEPTH = 0.25
CARRY_Y = 3.0
MOVE_COST = 1.0  # every travel costs this much plus its length
COST_PER_DIST = 0.5

SortingProblem = namedtuple("SortingProblem", ["parcels", "bins", "rail", "crane", "goal"])
# parcels: name -> (width, initial pose); bins: name -> (lo, hi); crane: its initial configuration;
# goal: parcel -> bin


def parcel_interval(width, p):
    return p[0] - width / 2, p[0] + width / 2


def intervals_overlap(i1, i2):
    return i1[0] < i2[1] and i2[0] < i1[1]


def sample_in_bin(width, interval):
    lo, hi = interval[0] + width / 2, interval[1] - width / 2
    if hi < lo:
        return None
    return np.array([np.random.uniform(lo, hi), 0.0])


def get_place_gen(widths, bins):
    def gen_fn(o, b):
        while True:
            p = sample_in_bin(widths[o], bins[b])
            if p is None:
                break
            yield (p,)

    return gen_fn


def get_hooks_fn(widths):
    def hooks_fn(o):
        w = widths[o]
        return [(np.array([dx, PARCEL_HEIGHT + HOOK_DEPTH]),) for dx in (-w / 4, 0.0, w / 4)]

    return hooks_fn


def reach_fn(o, p, h):
    return (p + h,)


def get_travel_fn(rail):
    def travel_fn(q1, q2):
        if not (rail[0] <= q1[0] <= rail[1] and rail[0] <= q2[0] <= rail[1]):
            return None
        return ([q1, np.array([q1[0], CARRY_Y]), np.array([q2[0], CARRY_Y]), q2],)

    return travel_fn


def get_clear_test(widths):
    def test(o1, p1, o2, p2):
        if o1 == o2:
            return True
        return not intervals_overlap(parcel_interval(widths[o1], p1), parcel_interval(widths[o2], p2))

    return test


def get_inside_test(widths, bins):
    def test(o, p, b):
        lo, hi = parcel_interval(widths[o], p)
        return bins[b][0] <= lo and hi <= bins[b][1]

    return test


def distance_fn(q1, q2):
    return MOVE_COST + COST_PER_DIST * np.linalg.norm(q2 - q1, ord=1)


# ---- problems ---------------------------------------------------------------------------------------------
FLOOR = "floor"
RAIL = (-9.0, 9.0)
CRANE = np.array([0.0, CARRY_Y])


def single():
    """One parcel from the floor into the red bin."""
    parcels = {"P1": (1.0, np.array([-4.0, 0.0]))}
    bins = {FLOOR: (-8.0, 8.0), "red": (4.0, 6.0)}
    return SortingProblem(parcels, bins, RAIL, CRANE, {"P1": "red"})


def crowded():
    """P1 into the red bin, which P2 fills: P2 must make room first."""
    parcels = {"P1": (1.0, np.array([-4.0, 0.0])), "P2": (1.5, np.array([5.0, 0.0]))}
    bins = {FLOOR: (-8.0, 8.0), "red": (4.0, 6.0)}
    return SortingProblem(parcels, bins, RAIL, CRANE, {"P1": "red"})


def sorted_pair():
    """Two parcels, each into its own bin."""
    parcels = {"P1": (1.0, np.array([-5.0, 0.0])), "P2": (1.0, np.array([-3.0, 0.0]))}
    bins = {FLOOR: (-8.0, 8.0), "red": (2.0, 3.5), "blue": (5.0, 6.5)}
    return SortingProblem(parcels, bins, RAIL, CRANE, {"P1": "red", "P2": "blue"})


def out_of_reach():
    """The blue bin lies past the rail's end: no plan exists."""
    parcels = {"P1": (1.0, np.array([-4.0, 0.0]))}
    bins = {FLOOR: (-8.0, 8.0), "blue": (10.0, 12.0)}
    return SortingProblem(parcels, bins, RAIL, CRANE, {"P1": "blue"})


PROBLEMS = [single, crowded, sorted_pair, out_of_reach]
