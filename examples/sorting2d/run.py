"""sorting2d's PDDLStream side, shaped as a PDDLStream example's run.py: the stream map, the stream info
and the problem as Python ``(init, goal)`` with numpy values."""

from domains.pddlstream import (
    TOTAL_COST,
    And,
    Equal,
    FunctionInfo,
    Problem,
    StreamInfo,
    from_fn,
    from_gen_fn,
    from_list_fn,
    from_test,
)
from examples.sorting2d.primitives import (
    FLOOR,
    MOVE_COST,
    distance_fn,
    get_clear_test,
    get_hooks_fn,
    get_inside_test,
    get_place_gen,
    get_travel_fn,
    reach_fn,
)
from examples.sorting2d.primitives import PROBLEMS as PROBLEM_FNS


def stream_map(world):
    """The stream map of one problem (its widths, bins and rail), as pddlstream_from_problem builds it."""
    widths, bins, rail = world["widths"], world["bins"], world["rail"]
    return {
        "sample-place": from_gen_fn(get_place_gen(widths, bins)),
        "hooks": from_list_fn(get_hooks_fn(widths)),
        "reach": from_fn(reach_fn),
        "plan-travel": from_fn(get_travel_fn(rail)),
        "test-clear": from_test(get_clear_test(widths)),
        "test-inside": from_test(get_inside_test(widths, bins)),
        "distance": distance_fn,
    }


STREAM_INFO = {
    "test-inside": StreamInfo(eager=True, p_success=0),  # a pose in a bin: only for poses already known
    "distance": FunctionInfo(opt_fn=lambda q1, q2: MOVE_COST),  # a travel costs at least MOVE_COST
}


def create_problem(problem):
    init = [
        Equal((TOTAL_COST,), 0),
        ("Conf", problem.crane),
        ("AtConf", problem.crane),
        ("Free",),
        ("CanTravel",),
    ]
    init += [("Bin", b) for b in problem.bins]
    for o, (_width, pose) in problem.parcels.items():
        init += [("Parcel", o), ("Pose", o, pose), ("AtPose", o, pose), ("Fits", o, FLOOR)]
        init += [("Fits", o, b) for b in set(problem.goal.values()) if problem.goal.get(o) == b]
    goal = And(*[("Sorted", o, b) for o, b in problem.goal.items()])
    return init, goal


def world_values(problem):
    """What the stream map closes over, as the problem's context values (make_world gets them)."""
    widths = {o: width for o, (width, _pose) in problem.parcels.items()}
    return {"widths": widths, "bins": problem.bins, "rail": problem.rail}


def _problem(fn):
    def make():
        problem = fn()
        init, goal = create_problem(problem)
        return Problem(init, goal, world_values(problem))

    make.__name__ = fn.__name__
    return make


PROBLEMS = [_problem(fn) for fn in PROBLEM_FNS]
