"""sorting2d: a gantry crane sorts parcels into bins; a domain package written the way PDDLStream users write.

primitives.py holds the geometry as numpy functions, run.py the stream map (``from_gen_fn``, ``from_list_fn``,
``from_fn``, ``from_test`` and a cost function), ``STREAM_INFO`` and the problems as Python ``(init, goal)``
with numpy values; this module only names them for the package interface (domains/package.py). See README.md.
"""

from examples.sorting2d.run import PROBLEMS, STREAM_INFO, stream_map

DOMAIN_PDDL = "domain.pddl"
STREAM_PDDL = "stream.pddl"
NUMPY = True  # numeric inputs arrive as numpy arrays, as the functions of primitives.py expect
STREAMS = stream_map  # a function of the world: one stream map per problem, as in run.py
__all__ = ["DOMAIN_PDDL", "NUMPY", "PROBLEMS", "STREAMS", "STREAM_INFO", "STREAM_PDDL", "make_world"]


def make_world(values):
    """The problem's widths, bins and rail (its context values)."""
    return {"widths": values["widths"], "bins": values["bins"], "rail": values["rail"]}
