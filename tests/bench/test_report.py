"""Pure logic of the benchmark runner and report: task names, run order, summaries, CSV round trip."""

from __future__ import annotations

import pytest

from bench import report
from bench.paper import plan_runs
from bench.runs import Task, Validation, outcome_fields, parse_task, read_csv, write_csv
from services.coordinator.spec import JobOutcome


def row(task: str, planner: str, ok: bool, t: float, budget: float = 10.0, workers: int = 1) -> dict:
    family, _, n = task.partition("-")
    return {
        "task": task,
        "family": family,
        "bodies": int(n),
        "instance": 0,
        "planner": planner,
        "k": 50,
        "workers": workers,
        "budget_s": budget,
        "status": "succeeded" if ok else "failed",
        "success": int(ok),
        "time_s": t,
        "wall_s": t,
        "reason": None if ok else "no concrete plan within 9.9 s: tried 1",
    }


def test_parse_task_names_and_errors() -> None:
    assert parse_task("transport-3") == Task("transport", 3)
    assert parse_task("regrasp") == Task("regrasp", 1)
    assert parse_task("regrasp").spec(7) == {"family": "regrasp", "seed": 7}
    assert parse_task("cook-5").spec(2) == {"family": "cook", "seed": 2, "bodies": 5}
    for bad in ("transport-9", "cook", "kitchen-2", "cook-x"):
        with pytest.raises(ValueError, match=r"transport-1\.\.6, cook-1\.\.8"):
            parse_task(bad)


def test_percentile_interpolates() -> None:
    assert report.percentile([1.0], 90) == 1.0
    assert report.percentile([1.0, 2.0, 3.0, 4.0, 5.0], 50) == 3.0
    assert report.percentile([0.0, 10.0], 90) == pytest.approx(9.0)


def test_summarize_times_over_successes_failures_at_budget() -> None:
    rows = [
        row("transport-2", "eTAMP", True, 1.0),
        row("transport-2", "eTAMP", True, 3.0),
        row("transport-2", "eTAMP", False, 10.0),
        row("transport-1", "eTAMP", True, 0.5),
    ]
    s = report.summarize(rows)
    assert [x["task"] for x in s] == ["transport-1", "transport-2"]  # ordered by bodies
    t2 = s[1]
    assert t2["runs"] == 3 and t2["success_rate"] == pytest.approx(2 / 3)
    assert t2["median_s"] == 2.0 and t2["mean_s"] == 2.0
    assert t2["median_all_s"] == 3.0  # 1, 3 and the failure at its 10 s budget
    assert t2["failures"] == ["no concrete plan"]


def test_summary_of_only_failures_has_no_times() -> None:
    s = report.summarize([row("cook-2", "single-skeleton", False, 10.0)])[0]
    assert s["success_rate"] == 0 and s["median_s"] is None and s["p90_s"] is None
    assert "| cook-2 | single-skeleton | 1 | 1 | 0% | - | - | - |" in report.paper_table([s])


def test_paper_column_only_for_etamp() -> None:
    s = report.summarize(
        [row("transport-1", "eTAMP", True, 0.3), row("transport-1", "single-skeleton", True, 0.4)]
    )
    table = report.paper_table(s)
    assert "| transport-1 | eTAMP | 1 | 1 | 100% | 0.30 | 0.30 | 0.30 | 3.94 | 0.44 |" in table
    assert "| transport-1 | single-skeleton | 1 | 1 | 100% | 0.40 | 0.40 | 0.40 |  |  |" in table


def test_short_reason_keeps_the_kind_and_the_failing_stream() -> None:
    reason = (
        "no concrete plan within 19.7 s: tried 1 skeleton(s); most failures at inverse-kinematics: "
        "inverse-kinematics(body1): grasp: in collision: robot link 4 collides with body2 (481x)"
    )
    assert report.short_reason(reason) == "no concrete plan; most at inverse-kinematics: grasp: in collision"
    assert report.short_reason("no skeleton: SymK timed out") == "no skeleton: SymK timed out"


def test_plan_runs_cheapest_first_and_regrasp_once() -> None:
    tasks = [parse_task(t) for t in ("regrasp", "transport-2", "transport-1")]
    runs = plan_runs(tasks, 2, [1, 2], ["eTAMP", "single-skeleton"], 30.0, regrasp_once=True)
    assert (
        len(runs) == 2 * 2 * 2 * 2 + 2
    )  # transport: 2 tasks x 2 planners x 2 workers x 2 instances; regrasp: 2
    assert [r.workers for r in runs] == sorted(r.workers for r in runs)
    w1 = [r for r in runs if r.workers == 1]
    assert [(r.task.name, r.planner) for r in w1[:2]] == [("transport-1", "eTAMP")] * 2
    assert w1[-1].task.family == "regrasp" and {r.planner for r in runs if r.task.family == "regrasp"} == {
        "eTAMP"
    }
    assert all(r.workers == 1 for r in runs if r.task.family == "regrasp")


def test_outcome_fields_and_csv_round_trip(tmp_path) -> None:
    ok = JobOutcome(
        status="succeeded",
        plan={"cost": 4.5},
        stats={
            "elapsed_s": 1.25,
            "skeleton_stage": {"count": 50, "timings": {"total": 0.5}},
            "search": {
                "iterations": 3,
                "evaluations": 9,
                "cache_hits": 1,
                "skeletons_tried": 2,
                "stopped_by": "first",
                "stream_time": {
                    "inverse-kinematics": {"evaluations": 6, "seconds": 0.12, "mean_ms": 20.0},
                    "plan-base-motion": {"evaluations": 3, "seconds": 0.006, "mean_ms": 2.0},
                },
            },
        },
    )
    fields = outcome_fields(ok, wall=1.3, validation=Validation(True, "", 0.2))
    assert abs(fields["eval_s"] - 0.126) < 1e-12 and '"inverse-kinematics"' in fields["stream_time"]
    assert fields["success"] == 1 and fields["time_s"] == 1.25 and fields["cost"] == 4.5
    assert fields["valid"] == 1 and fields["validation_s"] == 0.2 and fields["validation_issue"] == ""
    assert fields["skeleton_s"] == 0.5 and fields["skeletons_tried"] == 2
    bad = outcome_fields(JobOutcome(status="failed", reason="no skeleton: x"), wall=2.0)
    assert bad["success"] == 0 and bad["time_s"] == 2.0 and bad["cost"] is None and bad["valid"] is None
    base = {
        "task": "cook-2",
        "family": "cook",
        "bodies": 2,
        "instance": 1,
        "planner": "eTAMP",
        "k": 50,
        "workers": 0,
        "budget_s": 30.0,
    }
    path = tmp_path / "runs.csv"
    write_csv([{**base, **fields}, {**base, **bad}], path)
    back = read_csv(path)
    assert back[0]["time_s"] == 1.25 and back[0]["iterations"] == 3 and back[1]["cost"] is None
    assert back[1]["reason"] == "no skeleton: x" and back[0]["workers"] == 0
    assert back[0]["valid"] == 1 and back[1]["valid"] is None and back[0]["validation_s"] == 0.2
    assert abs(back[0]["eval_s"] - 0.126) < 1e-12 and back[1]["eval_s"] == 0.0


def test_a_plan_the_validator_rejects_is_no_success() -> None:
    plan = JobOutcome(status="succeeded", plan={"cost": 1.0}, stats={"elapsed_s": 1.0})
    issue = "action 3 place, step 23: body3 is placed overlapping body2 (60.0 mm)"
    rejected = outcome_fields(plan, wall=1.0, validation=Validation(False, issue, 0.1))
    assert rejected["success"] == 0 and rejected["valid"] == 0 and rejected["status"] == "succeeded"
    assert rejected["reason"] == f"invalid plan: {issue}" and rejected["validation_issue"] == issue
    unchecked = outcome_fields(plan, wall=1.0)
    assert unchecked["success"] == 0 and unchecked["reason"] == "invalid plan: not validated"
    rows = [
        {
            **rejected,
            "task": "transport-2",
            "family": "transport",
            "bodies": 2,
            "planner": "eTAMP",
            "workers": 1,
            "budget_s": 10.0,
        }
    ]
    summary = report.summarize(rows)[0]
    assert summary["success_rate"] == 0 and summary["failures"][0].startswith("invalid plan: action 3 place")
    assert report.invalid_note(rows) == "1 plans checked, 1 rejected"


def test_plan_table_targets_met_only_with_full_success() -> None:
    from bench.plan import table

    rows = [
        row("transport-1", "eTAMP", True, 0.3, workers=0),
        row("transport-2", "eTAMP", True, 0.2, workers=0),
        row("transport-2", "eTAMP", False, 10.0, workers=0),
        row("transport-1", "single-skeleton", True, 0.4),
        row("cook-6", "eTAMP", True, 4.0, workers=2),
    ]
    for r in rows:
        r.update(skeleton_s=0.1, skeleton_planner="kstar", evaluations=10, eval_s=0.1, stream_time="{}")
    text = table(rows, "etamp bench plan")
    assert (
        "| transport-1 | eTAMP | 0 | 1 | 100% | 0.30 | 0.30 | 0.10 | 10 | 10.00 | kstar | >= 100%, <= 0.16 s "
        "| no | yes | 3.94 |" in text
    )
    assert (
        "| transport-2 | eTAMP | 0 | 2 | 50% | 0.20 | 0.20 | 0.10 | 10.0 | 10.00 | kstar "
        "| >= 100%, <= 0.38 s "
        "| no | yes | 11.95 |" in text
    )
    assert (
        "| transport-1 | single-skeleton | 1 | 1 | 100% | 0.40 | 0.40 | 0.10 | 10 | 10.00 | kstar |  |  |"
        in text
    )
    # cook-6 needs its evaluations under 15 ms as well
    assert (
        "| cook-6 | eTAMP | 2 | 1 | 100% | 4.00 | 4.00 | 0.10 | 10 | 10.00 | kstar "
        "| >= 100%, < 5 s, eval < 15 ms | yes |" in text
    )
    rows[-1]["eval_s"] = 0.2
    assert "eval < 15 ms | no |" in table(rows, "x")
    rows[0]["time_s"] = 0.16  # no slower than the earlier median is enough
    assert (
        "| transport-1 | eTAMP | 0 | 1 | 100% | 0.16 | 0.16 | 0.10 | 10 | 10.00 | kstar "
        "| >= 100%, <= 0.16 s | yes |" in table(rows, "x")
    )
