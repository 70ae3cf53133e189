"""Toy problem generator: ``make_world(bodies, seed)`` and its PDDL problem text.

``body1`` (short) stands near the back of ``region1``; ``body2 .. bodyN`` (tall) stand in front of it,
between it and the robot, so the cheapest skeleton (pick ``body1`` at once) is geometrically infeasible
whenever there is a blocker: both grasps of ``body1`` are blocked (paper Fig. 1b). Moving the blockers
first, behind ``body1`` or onto ``region2``, works.
"""

from __future__ import annotations

import random
from importlib import resources

from .world import Body, Region, ToyWorld

SHORT, TALL, WIDTH = 0.1, 0.3, 0.06


def make_world(bodies: int = 2, seed: int = 0) -> ToyWorld:
    if not 1 <= bodies <= 4:
        raise ValueError(f"the toy family takes 1 to 4 bodies, got {bodies}")
    rng = random.Random(seed)
    x1 = round(0.36 + rng.uniform(-0.01, 0.01), 4)
    items = [Body("body1", x1, WIDTH, SHORT)]
    for i in range(2, bodies + 1):
        items.append(Body(f"body{i}", round(x1 - 0.1 * (i - 1), 4), WIDTH, TALL))
    regions = (Region("region1", 0.0, 0.5), Region("region2", 0.7, 1.2))
    return ToyWorld(tuple(items), regions)


def problem_pddl(world: ToyWorld) -> str:
    bodies = " ".join(b.name for b in world.bodies)
    regions = " ".join(r.name for r in world.regions)
    poses = " ".join(f"p_{b.name}" for b in world.bodies)
    init = ["(HandEmpty)", "(CanMove)", "(Conf q0)", "(AtConf q0)"]
    for b in world.bodies:
        p = f"p_{b.name}"
        home = next(r.name for r in world.regions if r.lo <= b.x <= r.hi)
        init += [
            f"(Graspable {b.name})",
            f"(Pose {b.name} {p})",
            f"(AtPose {b.name} {p})",
            f"(Supported {b.name} {p} {home})",
        ]
        init += [f"(Stackable {b.name} {r.name})" for r in world.regions]
    lines = "\n    ".join(init)
    return f"""(define (problem toy-{len(world.bodies)}-bodies)
  (:domain toy-transport)
  (:objects {bodies} - body {regions} - region {poses} - pose q0 - conf)
  (:init
    {lines}
    (= (total-cost) 0))
  (:goal (On {world.goal_body} {world.goal_region}))
  (:metric minimize (total-cost)))
"""


def pddl_texts(world: ToyWorld) -> tuple[str, str, str]:
    """(domain, stream, problem) PDDL texts for ``world``."""
    pkg = resources.files("domains.toy")
    return (pkg / "domain.pddl").read_text(), (pkg / "stream.pddl").read_text(), problem_pddl(world)
