"""The shared benchmark runner: plan one (task, instance, planner, workers, budget) and return one row.

``etamp bench paper`` and ``etamp bench plan`` both build their tables from these rows, so a row means
the same thing in both. A run is bounded twice: the job's own budget, and a hard guard that cancels the
job and, if it still does not return, abandons it and records ``status="hung"`` so a suite never hangs.

A run succeeds only when the planner returned a plan *and* the independent validator
(``services/validator``) accepts it: ``valid`` (1/0, empty without a plan) and the validator's first issue
are in every row; the validation is not part of ``time_s``.
"""

from __future__ import annotations

import csv
import json
import threading
import time
from collections.abc import Iterable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

PLANNERS: dict[str, int] = {
    "eTAMP": 50,
    "single-skeleton": 1,
}  # planner name -> k (the paper's baseline: one skeleton)
# variants of eTAMP measured against it: without failure-directed skeletons (issue 12),
# and the paper's fixed top-k
VARIANTS: dict[str, dict[str, Any]] = {
    "eTAMP": {},
    "eTAMP-undirected": {"directed": False},
    "eTAMP-fixed-k": {"max_skeletons": 50},
    "single-skeleton": {"max_skeletons": 1},
}
PLANNERS.update({"eTAMP-undirected": 50, "eTAMP-fixed-k": 50})
CANCEL_GRACE_S = 10.0  # after the budget, how long a job may run before it is cancelled
ABANDON_GRACE_S = 20.0  # after the cancel, how long before the run is abandoned as hung

FIELDS = [
    "task",
    "family",
    "bodies",
    "instance",
    "planner",
    "k",
    "workers",
    "budget_s",
    "status",
    "success",
    "time_s",
    "wall_s",
    "cost",
    "skeleton_s",
    "skeletons",
    "skeletons_tried",
    "iterations",
    "evaluations",
    "cache_hits",
    "eval_s",
    "stream_time",
    "stopped_by",
    "skeleton_planner",
    "valid",
    "validation_s",
    "validation_issue",
    "reason",
]


@dataclass(frozen=True)
class Task:
    """A task row of a benchmark: a family with its number of bodies (regrasp has one)."""

    family: str
    bodies: int = 1

    @property
    def name(self) -> str:
        return f"{self.family}-{self.bodies}"

    def spec(self, seed: int) -> dict[str, Any]:
        task: dict[str, Any] = {"family": self.family, "seed": seed}
        if self.family != "regrasp":
            task["bodies"] = self.bodies
        return task


def parse_task(text: str) -> Task:
    """``transport-2`` / ``cook-5`` / ``regrasp`` -> Task; a ValueError says what is accepted."""
    family, _, n = text.strip().partition("-")
    if family == "regrasp" and n in ("", "1"):
        return Task("regrasp", 1)
    from domains.registry import FAMILIES

    limits = {name: fam.max_bodies for name, fam in FAMILIES.items() if name != "regrasp"}
    if family not in limits or not n.isdigit() or not 1 <= int(n) <= limits[family]:
        ranges = ", ".join(f"{name}-1..{m}" for name, m in limits.items())
        raise ValueError(f"unknown task {text!r}: use {ranges} or regrasp")
    return Task(family, int(n))


@dataclass(frozen=True)
class Run:
    """One planned run of a benchmark."""

    task: Task
    instance: int  # the seed of the scene instance and of the search
    planner: str  # a key of PLANNERS
    workers: int  # 0: in-process; N: N local worker processes
    budget_s: float


def run_one(factory: Any, run: Run) -> dict[str, Any]:
    """Plan ``run`` with evaluators from ``factory`` (see ``services.coordinator.evaluator_factory``);
    one CSV row."""
    from services.coordinator.pipeline import run_pipeline
    from services.coordinator.spec import JobSpec

    spec = JobSpec(
        task=run.task.spec(run.instance),
        k=PLANNERS[run.planner],
        budget_s=run.budget_s,
        stop="first",
        seed=run.instance,
        **VARIANTS.get(run.planner, {}),
    )
    cancel = threading.Event()
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["outcome"] = run_pipeline(spec, factory, cancel=cancel)
        except Exception as exc:  # a crash of one run is a row, not the end of the suite
            box["error"] = f"{type(exc).__name__}: {exc}"

    started = time.monotonic()
    thread = threading.Thread(target=target, name=f"bench-{run.task.name}-{run.instance}", daemon=True)
    thread.start()
    thread.join(run.budget_s + CANCEL_GRACE_S)
    if thread.is_alive():
        cancel.set()
        thread.join(ABANDON_GRACE_S)
    wall = time.monotonic() - started
    row = _base_row(run)
    if thread.is_alive():
        return {
            **row,
            "status": "hung",
            "success": 0,
            "time_s": wall,
            "wall_s": wall,
            "reason": f"did not return {ABANDON_GRACE_S:g} s after being cancelled at the budget",
        }
    if "error" in box:
        return {
            **row,
            "status": "error",
            "success": 0,
            "time_s": wall,
            "wall_s": wall,
            "reason": box["error"],
        }
    return {**row, **outcome_fields(box["outcome"], wall, validate(box["outcome"]))}


@dataclass(frozen=True)
class Validation:
    ok: bool
    first_issue: str
    elapsed_s: float


def validate(outcome: Any) -> Validation | None:
    """The independent validator's verdict on the outcome's plan (None when there is no plan)."""
    if outcome.status != "succeeded" or outcome.plan is None:
        return None
    from services.validator import validate_plan

    started = time.perf_counter()
    try:
        report = validate_plan(outcome.plan)
    except Exception as exc:  # a validator crash is a bug to report, and never a success
        why = f"the validator crashed: {type(exc).__name__}: {exc}"
        return Validation(False, why, time.perf_counter() - started)
    return Validation(report.ok, report.first_issue, time.perf_counter() - started)


def _base_row(run: Run) -> dict[str, Any]:
    return {
        "task": run.task.name,
        "family": run.task.family,
        "bodies": run.task.bodies,
        "instance": run.instance,
        "planner": run.planner,
        "k": PLANNERS[run.planner],
        "workers": run.workers,
        "budget_s": run.budget_s,
    }


def outcome_fields(outcome: Any, wall: float, validation: Validation | None = None) -> dict[str, Any]:
    """The measured columns of a row from a JobOutcome and the validator's verdict on its plan (pure:
    unit-testable). A plan the validator rejects (or did not see) is no success."""
    st = outcome.stats or {}
    sk = st.get("skeleton_stage") or {}
    se = st.get("search") or {}
    plan = outcome.plan or {}
    ok = outcome.status == "succeeded"
    valid = ok and validation is not None and validation.ok
    reason = (outcome.reason or "")[:600]
    if ok and not valid:
        reason = f"invalid plan: {validation.first_issue if validation else 'not validated'}"[:600]
    return {
        "status": outcome.status,
        "success": int(valid),
        "time_s": float(st.get("elapsed_s", wall)),
        "wall_s": wall,
        "cost": plan.get("cost") if ok else None,
        "skeleton_s": _first_skeleton_s(sk),
        "skeletons": sk.get("count"),
        "skeletons_tried": se.get("skeletons_tried"),
        "iterations": se.get("iterations"),
        "evaluations": se.get("evaluations"),
        "cache_hits": se.get("cache_hits"),
        # the evaluators' own time, per stream kind (JSON) and in all
        "eval_s": sum(float(v.get("seconds", 0.0)) for v in (se.get("stream_time") or {}).values()),
        "stream_time": json.dumps(se.get("stream_time") or {}, sort_keys=True),
        "stopped_by": se.get("stopped_by"),
        "skeleton_planner": sk.get("planner"),
        "valid": None if not ok else int(valid),
        "validation_s": validation.elapsed_s if validation else None,
        "validation_issue": (validation.first_issue if validation else "")[:300],
        "reason": reason,
    }


def _first_skeleton_s(stage: dict[str, Any]) -> float | None:
    """When the search could start: the first skeleton's time (the whole stage's, for older results)."""
    first = stage.get("first_skeleton_s")
    if isinstance(first, int | float) and first >= 0:
        return float(first)
    return (stage.get("timings") or {}).get("total")


@contextmanager
def factories(worker_counts: Iterable[int]) -> Iterator[dict[int, Any]]:
    """One evaluator factory per workers setting, open for the whole series (worker processes start once)."""
    from services.coordinator.evaluator_factory import evaluator_factory

    with ExitStack() as stack:
        yield {w: stack.enter_context(evaluator_factory(workers=w)) for w in sorted(set(worker_counts))}


WARMUP = Run(Task("transport", 1), 0, "single-skeleton", 0, 10.0)  # imports, first SymK call, first world


def run_series(
    runs: list[Run],
    *,
    csv_path: Path | None = None,
    progress: bool = True,
    title: str = "planning",
    warmup: bool = True,
) -> list[dict[str, Any]]:
    """Run ``runs`` in order (grouped by workers), appending each row to ``csv_path`` as it finishes.

    With ``warmup`` one unrecorded transport-1 job runs first on each factory: the first job of a process
    otherwise pays about a second of one-off costs (imports, the first planner call, worker worlds).
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    rows: list[dict[str, Any]] = []
    writer = _CsvAppender(csv_path) if csv_path is not None else None
    bar = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        disable=not progress,
    )
    with bar:
        job = bar.add_task(title, total=len(runs))
        for workers in sorted({r.workers for r in runs}):
            with factories([workers]) as facs:
                if warmup:
                    run_one(facs[workers], Run(WARMUP.task, 0, WARMUP.planner, workers, WARMUP.budget_s))
                for run in (r for r in runs if r.workers == workers):
                    bar.update(job, description=f"{run.task.name} #{run.instance} {run.planner} w={workers}")
                    row = run_one(facs[workers], run)
                    rows.append(row)
                    if writer is not None:
                        writer.write(row)
                    ok = "ok" if row["success"] else ("invalid" if row.get("valid") == 0 else row["status"])
                    bar.console.print(
                        f"{row['task']:12} #{row['instance']:<3} {row['planner']:16} w={workers} "
                        f"{ok:9} {row['time_s']:7.2f} s"
                    )
                    bar.advance(job)
    return rows


class _CsvAppender:
    """Writes the header once, then one flushed row per run (a killed suite keeps what it measured)."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = path.open("w", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=FIELDS, extrasaction="ignore")
        self._writer.writeheader()
        self._file.flush()

    def write(self, row: dict[str, Any]) -> None:
        self._writer.writerow(row)
        self._file.flush()


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """All ``rows`` to ``path`` in the runs.csv layout."""
    writer = _CsvAppender(path)
    for row in rows:
        writer.write(row)


def read_csv(path: Path) -> list[dict[str, Any]]:
    """Rows of a runs.csv with numbers as numbers (empty cells -> None)."""
    ints = {
        "bodies",
        "instance",
        "k",
        "workers",
        "success",
        "skeletons",
        "skeletons_tried",
        "iterations",
        "evaluations",
        "cache_hits",
        "valid",
    }
    floats = {"budget_s", "time_s", "wall_s", "cost", "skeleton_s", "validation_s", "eval_s"}
    rows = []
    with path.open(newline="") as f:
        for raw in csv.DictReader(f):
            row: dict[str, Any] = {}
            for key, value in raw.items():
                if value in ("", None):
                    row[key] = None
                elif key in ints:
                    row[key] = int(float(value))
                elif key in floats:
                    row[key] = float(value)
                else:
                    row[key] = value
            rows.append(row)
    return rows
