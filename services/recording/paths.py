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


def body(name: str) -> str:
    return f"{BODIES}/{name}"


def link(name: str) -> str:
    return f"{ROBOT}/{name}"


# metrics are grouped so that each plot holds numbers of one scale (one time-series view per group)
METRIC_GROUPS = ("quality", "progress", "rates", "workers", "failures", "job")
_QUALITY = ("best_cost", "best_reward", "root_value", "reward", "cost")
_WORKERS = ("in_flight", "busy_workers", "workers", "idle_workers", "queue")
_SKIP = ("elapsed_s",)  # already the search_time timeline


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
