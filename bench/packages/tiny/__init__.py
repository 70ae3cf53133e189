"""tiny: the smallest domain package worth planning: one stream, one action (for `etamp bench startup`).

A visitor picks a spot in a room (a free generator of numbers) and visits it; the goal is to have visited
the kitchen. Planning it takes a few milliseconds, so `etamp plan` on it measures the command's start-up.
"""

from __future__ import annotations

import random

DOMAIN_PDDL = "domain.pddl"
STREAM_PDDL = "stream.pddl"
EXAMPLE = ("problem.pddl", "values.json")


def pick_spot(room):
    lo, hi = room
    while True:
        yield (round(random.uniform(lo, hi), 3),)


STREAMS = {"pick-spot": pick_spot}
