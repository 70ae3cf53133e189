"""One planning job, end to end: scene -> top-k skeletons -> PW-UCT search -> plan file (paper Alg. 7).

Shared by ``etamp plan`` (one process) and the job service (workers over Zenoh): the caller supplies the
stream evaluator, so the pipeline neither knows nor cares where streams run.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal

from domains.prepare import plan_actions
from services.coordinator.job import JobOutcome, JobParams
from services.coordinator.problem import JobInputError, prepare
from services.planner.evaluation import StreamEvaluator

if TYPE_CHECKING:
    from services.coordinator.spec import JobSpec  # the HTTP edge's model (pydantic): the service's jobs

log = logging.getLogger(__name__)

Progress = Callable[[dict[str, Any]], None]
EvaluatorFactory = Callable[[dict[str, Any]], StreamEvaluator]  # scene dict -> evaluator bound to its world
POOL_COUNTERS = (
    "submitted",
    "dispatched",
    "completed",
    "stream_failures",
    "redispatched",
    "timeouts",
    "failed",
)
MAX_LISTED_SKELETONS = 50  # skeletons listed in the progress report (the dashboard's table)


def run_pipeline(
    spec: JobSpec | JobParams,
    evaluator_factory: EvaluatorFactory,
    *,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    recorder: Any | None = None,
    planner: str = "auto",
    in_flight: int | None = None,
    prepared: Any | None = None,
    root_widening: Literal["work", "visits"] = "work",
) -> JobOutcome:
    """Run one job within ``spec.budget_s``. A planning failure is an outcome, never an exception.
    ``spec``: the service's validated request, or ``etamp plan``'s checked flags (plain data).

    The skeleton producer starts at once and keeps planning in the background; the search starts with its
    first skeleton and asks it for more as the root widens (Alg. 7 with the skeleton stage on demand).
    ``prepared``: the task already prepared by the caller (``etamp plan`` checks it first), else here: once
    per job, by its domain (domains/prepare.py); what the job does next it asks of the prepared job."""
    from services.planner import plan as plan_task
    from services.planner.facade import start_skeletons

    started = time.monotonic()
    cancel = cancel or threading.Event()
    emit = progress or (lambda _p: None)

    def elapsed() -> float:
        return time.monotonic() - started

    try:
        job = prepared if prepared is not None else prepare(spec.task, spec.optimistic_values)
    except JobInputError as exc:
        return JobOutcome(status="failed", reason=f"invalid task: {exc}")
    if cancel.is_set():  # preparing a large problem takes a while: a cancel or the budget may come first
        return JobOutcome(status="cancelled", reason="cancelled by request", stats={"elapsed_s": elapsed()})
    if elapsed() >= spec.budget_s:
        return JobOutcome(
            status="failed",
            reason=f"the budget of {spec.budget_s:g} s ran out while the task was read and checked "
            f"({elapsed():.2f} s), before the skeleton stage started; give the job a longer budget_s",
            stats={"elapsed_s": elapsed()},
        )
    if recorder is not None:
        job.start_recording(recorder)  # a scene's world, or a package problem's line

    emit({"phase": "skeletons", "elapsed_s": elapsed()})
    # the skeleton stage plans while the evaluator is set up (worlds built, the job bound to the workers)
    producer = start_skeletons(
        job.symbolic,
        job.model,
        k=spec.k,
        planner=planner,
        max_skeletons=spec.max_skeletons,
        budget_s=max(0.001, spec.budget_s - elapsed()),  # the job's budget, not a fresh one
    )
    # an in-process factory evaluates in the world the preparation built (in_process_worlds.InProcessWorlds)
    bind_prepared = getattr(evaluator_factory, "prepared", None)
    try:
        evaluator = bind_prepared(job) if bind_prepared is not None else evaluator_factory(job.scene_dict)
    except BaseException:
        producer.close()
        raise
    search_budget_s = max(0.001, spec.budget_s - elapsed())
    observer = ProgressObserver(emit, started, recorder)
    pool = getattr(evaluator, "pool", None)  # a worker pool reports dispatches, losses and re-dispatches
    before: dict[str, Any] = pool.stats() if pool is not None else {}
    emit({"phase": "search", "elapsed_s": elapsed()})
    try:
        result = plan_task(
            job.symbolic,
            job.model,
            evaluator,
            budget_s=search_budget_s,
            seed=spec.seed,
            stop=spec.stop,
            in_flight=spec.in_flight or in_flight or evaluator.capacity,
            directed=spec.directed,
            root_widening=root_widening,
            observer=observer,
            cancel=cancel,
            skeletons=producer,
        )
    finally:
        producer.close()
        evaluator.close()
    stats: dict[str, Any] = {"skeleton_stage": result.skeleton_stage}
    stats["search"] = result.stats
    # the last word on progress: throttled reports during the search may lag behind its end
    emit(
        {
            "phase": "search",
            **result.stats,
            "best_cost": result.cost,
            "best_reward": result.reward,
            "elapsed_s": elapsed(),
            "skeletons": observer.skeleton_rows,
        }
    )
    if pool is not None:
        stats["workers"] = _pool_delta(before, pool.stats())
    stats["elapsed_s"] = elapsed()
    stats["best_over_time"] = [list(p) for p in result.best_over_time]
    if result.status != "succeeded" or result.plan is None:
        stats["skeletons"] = [s.to_json() for s in result.skeletons]
        if result.status == "cancelled":
            return JobOutcome(status="cancelled", reason="cancelled by request", stats=stats)
        reason = first_skeleton_late(result, producer, spec) or result.reason or "no concrete plan found"
        if recorder is not None and not result.searched:
            recorder.failure("skeletons", reason)
        return JobOutcome(status="failed", reason=reason, stats=stats)
    skeleton = result.searched[result.plan.skeleton_index]
    fields: dict[str, Any] = {
        "time_s": elapsed(),
        "cost": result.plan.cost,
        "skeleton": skeleton.to_json(),
        "stats": stats,
    }
    plan_json = job.plan_json(plan_actions(result.plan), **fields)
    if recorder is not None:
        job.record_plan(recorder, plan_json)
    return JobOutcome(
        status="succeeded", plan=plan_json, stats=stats, warning=early_stop_warning(result.stats, spec)
    )


def first_skeleton_late(result: Any, producer: Any, spec: JobSpec | JobParams) -> str | None:
    """The reason of a search that ended with no skeleton because the budget ran out first (the skeleton
    stage was still expanding, grounding or planning), or None when that is not why it found none."""
    if result.searched or result.stats.get("stopped_by") not in ("budget", "no skeletons"):
        return None
    stage = producer.interrupted_at
    if result.stats.get("stopped_by") == "no skeletons" and not stage:
        return None  # the stage ended on its own (no plan exists, or it failed): its reason stands
    return (
        f"the budget of {spec.budget_s:g} s ran out before the skeleton stage found a first skeleton (it "
        f"was {stage or 'still planning'}); this says nothing about whether a plan exists: give the job a "
        "longer budget_s"
    )


EARLY_STOPS = {
    "evaluator unavailable": "the stream evaluations stopped (workers unreachable)",
    "node limit": "the search tree reached its node limit",
    "no progress": "the search could not make progress",
}


def early_stop_warning(search_stats: dict[str, Any], spec: JobSpec | JobParams) -> str | None:
    """Why a successful search ended before it was meant to (its budget, or its first plan), or None."""
    why = search_stats.get("stopped_by")
    if why not in EARLY_STOPS:
        return None
    detail = f": {search_stats['unavailable']}" if search_stats.get("unavailable") else ""
    return (
        f"stopped early after {search_stats.get('elapsed_s', 0):.1f} s of the {spec.budget_s:g} s budget: "
        f"{EARLY_STOPS[why]}{detail}; the plan is the best found until then, "
        "a full run may find a cheaper one"
    )


def _pool_delta(before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    """The pool's counters during this job (pool-wide: jobs that ran at the same time are included)."""
    delta: dict[str, Any] = {k: after[k] - before.get(k, 0) for k in POOL_COUNTERS if k in after}
    old = before.get("per_worker_completed") or {}
    delta["per_worker_completed"] = {
        w: n - old.get(w, 0)
        for w, n in (after.get("per_worker_completed") or {}).items()
        if n - old.get(w, 0)
    }
    delta["workers_alive"] = after.get("workers_alive")
    return delta


def skeleton_summary(skeleton: Any) -> dict[str, Any]:
    """A skeleton in one table row: its rank, cost and actions (objects only, no placeholders)."""
    actions = " ".join(
        f"{a.action}({','.join(x for x in a.args if not x.startswith('#'))})"
        for a in skeleton.actions
        if not a.action.startswith("move")
    )
    return {"index": skeleton.index, "cost": skeleton.cost, "level": skeleton.level, "actions": actions}


class ProgressObserver:
    """Turns search events into throttled progress dicts and forwards every tree event to the recorder."""

    def __init__(self, emit: Progress, started: float, recorder: Any | None, every_s: float = 0.25) -> None:
        self._emit = emit
        self._started = started
        self._recorder = recorder
        self._every = every_s
        self._last = 0.0
        self.best_cost: float | None = None
        self.skeleton_rows: list[dict[str, Any]] = []  # the skeletons admitted so far (the dashboard's table)

    def __getattr__(self, name: str) -> Any:
        # Tree events the recorder understands go to it; the rest are not observed at all.
        if name.startswith("on_") and self._recorder is not None:
            target = getattr(self._recorder, name, None)
            if callable(target):
                return target
        raise AttributeError(name)

    def on_skeleton_added(self, index: int, skeleton: Any) -> None:
        if len(self.skeleton_rows) < MAX_LISTED_SKELETONS:
            self.skeleton_rows.append(skeleton_summary(skeleton))
        if self._recorder is not None and hasattr(self._recorder, "on_skeleton_added"):
            self._recorder.on_skeleton_added(index, skeleton)
        self._emit(
            {
                "phase": "search",
                "skeletons_found": index + 1,
                "skeletons": list(self.skeleton_rows),
                "elapsed_s": time.monotonic() - self._started,
            }
        )

    def on_improved(self, cost: float, plan: Any) -> None:
        self.best_cost = cost
        if self._recorder is not None and hasattr(self._recorder, "on_improved"):
            self._recorder.on_improved(cost, plan)

    def on_iteration(self, iteration: int, stats: dict[str, Any]) -> None:
        if self._recorder is not None and hasattr(self._recorder, "on_iteration"):
            self._recorder.on_iteration(iteration, stats)
        now = time.monotonic()
        if now - self._last >= self._every:
            self._last = now
            self._emit(
                {
                    "phase": "search",
                    "iterations": iteration,
                    **stats,
                    "best_cost": self.best_cost,
                    "elapsed_s": now - self._started,
                }
            )
