"""pddlstream_tamp: PDDLStream's continuous_tamp example (2-D blocks, a suction robot) from its checkout.

A port, not a rewrite: ``DOMAIN_PDDL`` and ``STREAM_PDDL`` are the checkout's ``examples/continuous_tamp``
files, unchanged; ``STREAMS`` is run.py's stream map (``pddlstream_from_tamp``) over the checkout's
primitives.py, with ``domains.pddlstream``'s wrappers where run.py has PDDLStream's; ``STREAM_INFO`` is
run.py's ``stream_info``; ``PROBLEMS`` are primitives.py's ``PROBLEMS`` (mirror, tight, blocked,
blocked_cost, dual, cook) made with run.py's own ``create_problem``, with ``-n 2`` blocks as run.py's
default. Nothing of PDDLStream is in this tree: the checkout is ``$ETAMP_PDDLSTREAM_HOME`` (default
``~/.cache/etamp/pddlstream/pddlstream``, see examples/pddlstream_checkout.py); without it this module
does not import, and says why.

    etamp plan --package examples.pddlstream_tamp --problem-name blocked

See README.md and docs/porting-from-pddlstream.md (run.py beside this file).
"""

from __future__ import annotations

import importlib
from typing import Any

from domains.pddlstream import (
    FunctionInfo,
    Output,
    Problem,
    StreamInfo,
    defer_shared,
    from_fn,
    from_gen_fn,
    from_test,
    get_defer_all_unbound,
    get_defer_any_unbound,
)
from examples.pddlstream_checkout import example_file, example_module

EXAMPLE = "continuous_tamp"
primitives = example_module(EXAMPLE, "primitives")
# run.py's imports: from examples.continuous_tamp.primitives import get_pose_gen, collision_test, ...
get_pose_gen, collision_test, distance_fn = (
    primitives.get_pose_gen,
    primitives.collision_test,
    primitives.distance_fn,
)
inverse_kin_fn, get_region_test = primitives.inverse_kin_fn, primitives.get_region_test
plan_motion, duration_fn = primitives.plan_motion, primitives.duration_fn
MOVE_COST, GRASP = primitives.MOVE_COST, primitives.GRASP
implies = importlib.import_module("pddlstream.utils").implies  # from pddlstream.utils import implies

DOMAIN_PDDL = example_file(EXAMPLE, "domain.pddl")
STREAM_PDDL = example_file(EXAMPLE, "stream.pddl")
NUMPY = True  # run.py's values are numpy arrays: so are the inputs of its functions here
NUMBER = 2  # run.py's -n (number of blocks) default
COLLISIONS = True  # run.py's collisions=not args.cfree


def make_world(values: dict[str, Any]) -> Any:
    """What run.py's stream map closes over: ``tamp_problem.regions`` (a problem's context value)."""
    return values["regions"]


def STREAMS(regions: Any) -> dict[str, Any]:  # the package interface's name
    """run.py's ``stream_map`` of ``pddlstream_from_tamp(tamp_problem)``, over ``tamp_problem.regions``."""
    return {
        "s-grasp": from_fn(lambda b: Output(GRASP)),
        "s-region": from_gen_fn(get_pose_gen(regions)),
        "s-ik": from_fn(inverse_kin_fn),
        # 's-ik': from_gen_fn(unreliable_ik_fn),
        "s-motion": from_fn(plan_motion),
        "t-region": from_test(get_region_test(regions)),
        "t-cfree": from_test(lambda *args: implies(COLLISIONS, not collision_test(*args))),
        "dist": distance_fn,
        "duration": duration_fn,  # temporal
    }


# run.py's main(): stream_info ('gurobi-cfree' is a stream of the optimizer variant's file, not of this one)
defer_fn = defer_shared  # never_defer | defer_unique | defer_shared
STREAM_INFO = {
    "s-region": StreamInfo(defer_fn=defer_fn),
    "s-grasp": StreamInfo(defer_fn=defer_fn),
    "s-ik": StreamInfo(defer_fn=get_defer_all_unbound(inputs="?g")),  # defer_fn | defer_unbound
    "s-motion": StreamInfo(defer_fn=get_defer_any_unbound()),
    "t-cfree": StreamInfo(defer_fn=get_defer_any_unbound(), eager=False, verbose=False),
    "t-region": StreamInfo(eager=True, p_success=0),  # bound_fn is None
    "dist": FunctionInfo(eager=False, defer_fn=get_defer_any_unbound(), opt_fn=lambda q1, q2: MOVE_COST),
}


def _problem(problem_fn: Any) -> Any:
    """run.py's initialize() and create_problem(): ``problem_fn(args.number)``, then (init, goal)."""

    def make() -> Problem:
        run = example_module(EXAMPLE, "run")  # imported when a problem is made: workers never need it
        tamp_problem = problem_fn(NUMBER)
        init, goal = run.create_problem(tamp_problem)
        return Problem(init, goal, {"regions": tamp_problem.regions})

    make.__name__ = problem_fn.__name__
    return make


PROBLEMS = {fn.__name__: _problem(fn) for fn in primitives.PROBLEMS}
