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
METRICS = "metrics"
LOG = "log"
LOG_SEARCH = "log/search"
LOG_FAILURES = "log/failures"
LOG_JOB = "log/job"
LOG_PLAN = "log/plan"
PLAN_TEXT = "plan/action"

# timelines
ITERATION = "iteration"  # sequence: playouts finished
SEARCH_TIME = "search_time"  # duration: seconds since the recording opened (the job's elapsed time)
PLAN = "plan"  # duration: seconds into the plan's animation


def body(name: str) -> str:
    return f"{BODIES}/{name}"


def link(name: str) -> str:
    return f"{ROBOT}/{name}"


def metric(name: str) -> str:
    return f"{METRICS}/{name.strip('/').replace(' ', '_')}"
