"""pddlstream_discrete_tamp: PDDLStream's discrete_tamp example (blocks on a grid of poses) from its checkout.

A port, not a rewrite: ``DOMAIN_PDDL`` and ``STREAM_PDDL`` are the checkout's ``examples/discrete_tamp``
files, unchanged; ``STREAMS`` is run.py's stream map (``pddlstream_from_tamp``) over the checkout's
primitives.py, with ``domains.pddlstream``'s wrappers where run.py has PDDLStream's; ``PROBLEMS`` has
run.py's one problem (``get_shift_one_problem``) made into ``(init, goal)`` as run.py's
``pddlstream_from_tamp`` makes it. The checkout is ``$ETAMP_PDDLSTREAM_HOME`` (see
examples/pddlstream_checkout.py); without it this module does not import, and says why.

    etamp plan --package examples.pddlstream_discrete_tamp --problem-name shift_one
"""

from __future__ import annotations

from typing import Any

import numpy as np

from domains.pddlstream import TOTAL_COST, And, Equal, Problem, from_fn, from_gen_fn, from_test
from examples.pddlstream_checkout import example_file, example_module

EXAMPLE = "discrete_tamp"
primitives = example_module(EXAMPLE, "primitives")
# run.py's imports: from examples.discrete_tamp.primitives import GRASP, collision_test, distance_fn, ...
GRASP, collision_test, distance_fn = primitives.GRASP, primitives.collision_test, primitives.distance_fn
get_shift_one_problem = primitives.get_shift_one_problem

DOMAIN_PDDL = example_file(EXAMPLE, "domain.pddl")
STREAM_PDDL = example_file(EXAMPLE, "stream.pddl")
NUMPY = True  # run.py's values are numpy arrays: so are the inputs of its functions here


def make_world(values: dict[str, Any]) -> Any:
    """What run.py's stream map closes over: ``tamp_problem.poses`` (a problem's context value)."""
    return [np.array(p) for p in values["poses"]]


def STREAMS(poses: Any) -> dict[str, Any]:  # the package interface's name
    """run.py's ``stream_map`` of ``pddlstream_from_tamp(tamp_problem)``, over ``tamp_problem.poses``."""
    return {
        # 'sample-pose': from_gen_fn(lambda: ((np.array([x, 0]),) for x in range(len(poses), n_poses))),
        "sample-pose": from_gen_fn(lambda: ((p,) for p in poses)),
        "inverse-kinematics": from_fn(lambda p: (p + GRASP,)),
        "test-cfree": from_test(lambda *args: not collision_test(*args)),
        # 'collision': collision_test,  (no (:function (Collision ...)) in stream.pddl: nothing uses it)
        "distance": distance_fn,
    }


def _shift_one() -> Problem:
    """run.py's ``main()``: ``problem_fn = get_shift_one_problem``, then ``pddlstream_from_tamp``'s init
    and goal (its lines, unchanged but for the constant map, which is q100's value here)."""
    tamp_problem = get_shift_one_problem()
    initial = tamp_problem.initial
    assert initial.holding is None

    known_poses = list(initial.block_poses.values()) + list(tamp_problem.goal_poses.values())

    q100 = np.array([100, 100])
    init = [
        # Type(q100, 'conf'),
        ("CanMove",),
        ("Conf", q100),
        ("Conf", initial.conf),
        ("AtConf", initial.conf),
        ("HandEmpty",),
        Equal((TOTAL_COST,), 0),
    ]
    init += [("Block", b) for b in initial.block_poses.keys()]  # noqa: SIM118 (run.py's line)
    init += [("Pose", p) for p in known_poses]
    init += [("AtPose", b, p) for b, p in initial.block_poses.items()]
    goal = And(*[("AtPose", b, p) for b, p in tamp_problem.goal_poses.items()])
    return Problem(init, goal, {"poses": [p.tolist() for p in tamp_problem.poses]})


PROBLEMS = {"shift_one": _shift_one}
