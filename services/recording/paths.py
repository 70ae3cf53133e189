"""Entity paths and timelines of a job recording: the only place that spells them."""

from __future__ import annotations

WORLD = "world"
SURFACES = "world/surfaces"
REGIONS = "world/regions"
BODIES = "world/bodies"
ROBOT = "world/robot"
CAMERA = "world/camera"
TREE = "search/tree"
SKELETONS = "search/skeletons"
SKELETON_COSTS = "search/skeleton_costs"
LEGEND = "search/legend"
METRICS = "metrics"
LOG = "log"
LOG_SEARCH = "log/search"
LOG_FAILURES = "log/failures"
LOG_JOB = "log/job"
LOG_PLAN = "log/plan"
PLAN_TEXT = "plan/action"
PLAN_STEPS = "plan/steps"  # the newest plan's steps (replaced by each cheaper plan)

# timelines
ITERATION = "iteration"  # sequence: playouts finished
SEARCH_TIME = "search_time"  # duration: seconds since the recording opened (the job's elapsed time)
PLAN = "plan"  # duration: seconds into the animation of the newest plan (each cheaper plan replaces it)


CAMERA_VIEW = f"{CAMERA}/view"
GEOMETRY = "geometry"  # a moving entity's shape, in its own frame (a child of the entity that moves)
PLATFORM = "platform"  # the mobile Panda's base, a link entity like the arm's


def surface(name: str) -> str:
    return f"{SURFACES}/{name}"


def region(name: str) -> str:
    return f"{REGIONS}/{name}"


def body(name: str) -> str:
    return f"{BODIES}/{name}"


def body_geometry(name: str) -> str:
    return f"{body(name)}/{GEOMETRY}"


def link(name: str) -> str:
    return f"{ROBOT}/{name}"


def link_visual(name: str, index: int) -> str:
    """The ``index``-th visual mesh of a robot link (its URDF ``<visual>``, in the link's frame)."""
    return f"{link(name)}/visual_{index}"


def link_geometry(name: str) -> str:
    return f"{link(name)}/{GEOMETRY}"


# metrics are grouped so that each plot holds numbers of one scale (one time-series view per group)
METRIC_GROUPS = ("quality", "progress", "rates", "workers", "failures", "job")
_QUALITY = ("best_cost", "best_reward", "root_value", "reward", "cost")
_WORKERS = ("in_flight", "busy_workers", "workers", "idle_workers", "queue")
_SKIP = ("elapsed_s",)  # already the search_time timeline

# the recording's own numbers about the search
TREE_NODES = f"{METRICS}/progress/tree_nodes"
SKELETONS_ADMITTED = f"{METRICS}/progress/skeletons_admitted"
ITERATIONS_PER_S = f"{METRICS}/rates/iterations_per_s"
EVALUATIONS_PER_S = f"{METRICS}/rates/evaluations_per_s"
ROOT_VALUE = f"{METRICS}/quality/root_value"
BEST_COST = f"{METRICS}/quality/best_cost"


def metric_view(group: str) -> str:
    """The entity of one group's plot (every metric of the group is below it)."""
    return f"{METRICS}/{group}"


def failures(stream: str) -> str:
    """The count of ``stream``'s failed evaluations so far."""
    return f"{METRICS}/failures/{stream.strip('/').replace(' ', '_')}"


def metric_group(name: str) -> str | None:
    """The group of a bare metric name, or None for numbers that are not worth a plot."""
    if name in _SKIP:
        return None
    if name in _QUALITY:
        return "quality"
    if name.endswith("_per_s"):
        return "rates"
    if name in _WORKERS:
        return "workers"
    return None


def metric(name: str, default_group: str = "job") -> str | None:
    """``metrics/<group>/<name>``; a name with a ``/`` is taken as ``group/name`` already."""
    name = name.strip("/").replace(" ", "_")
    if "/" in name:
        return f"{METRICS}/{name}"
    if name in _SKIP:
        return None
    return f"{METRICS}/{metric_group(name) or default_group}/{name}"
