"""``etamp plan FAMILY ...``: plan one task end to end and write a plan file anyone can replay."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from domains.scene import FAMILIES
from services.cli import CliError
from services.coordinator.spec import JobOutcome, JobSpec


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("family", choices=FAMILIES, help="task family (custom: --scene FILE)")
    p.add_argument("--bodies", type=int, default=None, help="number of bodies (transport 1-4, cook 1-6)")
    p.add_argument("--seed", type=int, default=0, help="scene instance of the family (default 0)")
    p.add_argument("--search-seed", type=int, default=0, help="seed of the search (default 0)")
    p.add_argument("--scene", type=Path, help="scene JSON for the custom family")
    p.add_argument("--k", type=int, default=50, help="number of top-k skeletons (default 50)")
    p.add_argument("--budget", type=float, default=60.0, help="wall-clock budget in seconds (default 60)")
    p.add_argument("--stop", choices=("first", "budget"), default="first", help="first plan, or best within the budget")
    p.add_argument("--planner", choices=("symk", "kstar"), default="symk", help="top-k planner (default symk)")
    p.add_argument("--in-flight", type=int, default=None, help="playouts in flight (default: evaluator capacity)")
    p.add_argument("--workers", type=int, default=0,
                   help="0 (default): evaluate streams in this process; N: start N local worker processes")
    p.add_argument("--connect", default=None, help="use the workers reachable at a Zenoh router, e.g. tcp/host:7447")
    p.add_argument("--deployment", default="default", help="deployment name of the workers (with --connect)")
    p.add_argument("--out", type=Path, default=None, help="write the plan file here (JSON)")
    p.add_argument("--record", type=Path, default=None, help="write a Rerun recording (.rrd) here")
    p.add_argument("--view", action="store_true",
                   help="watch the job live in the native Rerun viewer (served from this process; with --record "
                        "the file is written too); the command ends when the viewer is closed")
    p.add_argument("--viewer", default=None, metavar="CMD",
                   help="the viewer command for --view (default: the rerun-sdk wheel's rerun), e.g. 'rerun --memory-limit 2GB'")
    p.add_argument("--json", action="store_true", help="print the outcome as JSON instead of a summary")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress")


def job_spec(args: argparse.Namespace) -> JobSpec:
    """The JobSpec these flags describe; a bad value is a CliError naming the flag."""
    if args.family == "custom":
        if args.scene is None:
            raise CliError("the custom family needs --scene FILE (a scene JSON; `GET /tasks` has its schema)")
        try:
            task: dict[str, Any] = {"family": "custom", "scene": json.loads(args.scene.read_text())}
        except (OSError, json.JSONDecodeError) as exc:
            raise CliError(f"cannot read scene {args.scene}: {exc}") from exc
    else:
        task = {"family": args.family, "seed": args.seed}
        if args.family != "regrasp":
            task["bodies"] = args.bodies if args.bodies is not None else 2
        elif args.bodies not in (None, 1):
            raise CliError("regrasp has exactly one body; drop --bodies")
    try:
        return JobSpec(task=task, k=args.k, budget_s=args.budget, stop=args.stop, seed=args.search_seed,
                       in_flight=args.in_flight)
    except ValidationError as exc:
        flags = {"k": "--k", "budget_s": "--budget", "bodies": "--bodies", "in_flight": "--in-flight"}
        parts = []
        for err in exc.errors():
            field = str(err["loc"][-1]) if err["loc"] else "?"
            parts.append(f"{flags.get(field, field)}: {err['msg']}")
        raise CliError("; ".join(parts)) from exc


def run(args: argparse.Namespace) -> int:
    from services.coordinator.evaluators import evaluator_factory
    from services.coordinator.pipeline import run_pipeline
    from services.recording.native import ViewerUnavailable, watch

    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(message)s")
    spec = job_spec(args)
    if args.workers < 0:
        raise CliError("--workers must be >= 0")
    if args.viewer is not None and not args.view:
        raise CliError("--viewer is the viewer command of --view; add --view")
    recorder = _open_recorder(args.record, spec, live=args.view)
    with contextlib.ExitStack() as stack:
        viewer = None
        if args.view:
            if recorder.live_url is None:
                raise CliError("the recording could not be served live (see the warning above); drop --view")
            try:
                viewer = stack.enter_context(watch(recorder.live_url, args.viewer))
            except ViewerUnavailable as exc:
                recorder.close()
                raise CliError(str(exc)) from None
        try:
            with evaluator_factory(workers=args.workers, connect=args.connect, deployment=args.deployment) as factory:
                outcome = run_pipeline(spec, factory, planner=args.planner, recorder=recorder,
                                       progress=_log_progress if args.verbose else None)
        finally:
            if recorder is not None:
                recorder.close()
        if args.out is not None:
            args.out.write_text(json.dumps(outcome.plan if outcome.plan is not None else _failed_plan(outcome), indent=1))
        if args.json:
            print(outcome.model_dump_json(indent=1))
        else:
            print(summary(outcome, args), flush=True)
        if viewer is not None:
            viewer.wait()  # the live server lives in this process: it serves the viewer until it is closed
    return 0 if outcome.status == "succeeded" else 1


def _open_recorder(path: Path | None, spec: JobSpec, *, live: bool = False) -> Any:
    if path is None and not live:
        return None
    from services.recording import JobRecording

    job_id = f"plan-{spec.task.family}-{getattr(spec.task, 'seed', 0)}-{spec.seed}"
    return JobRecording(path, job_id=job_id, live=live)


def _log_progress(p: dict[str, Any]) -> None:
    logging.info("progress: %s", {k: v for k, v in p.items() if v is not None})


def _failed_plan(outcome: JobOutcome) -> dict[str, Any]:
    return {"status": outcome.status, "reason": outcome.reason, "stats": outcome.stats, "actions": []}


def summary(outcome: JobOutcome, args: argparse.Namespace) -> str:
    st = outcome.stats
    sk = st.get("skeleton_stage", {})
    se = st.get("search", {})
    lines = [f"status: {outcome.status}" + (f" ({outcome.reason})" if outcome.reason else "")]
    if sk:
        lines.append(f"skeletons: {sk.get('count')} at level {sk.get('level')} in {sk.get('timings', {}).get('total', 0):.2f} s")
    if se:
        lines.append(
            f"search: {se.get('iterations')} iterations, {se.get('tree_nodes')} nodes, {se.get('evaluations')} evaluations "
            f"({se.get('cache_hits')} cached), {se.get('skeletons_tried')} skeletons tried, {se.get('elapsed_s', 0):.2f} s"
        )
    if outcome.plan is not None:
        plan = outcome.plan
        lines.append(f"plan: {len(plan['actions'])} actions, cost {plan['cost']:.3f}, total {plan['time_s']:.2f} s")
        for i, a in enumerate(plan["actions"], 1):
            lines.append(f"  {i:2d}. {a['name']}({', '.join(a.get('args', []))})")
    if args.out is not None:
        lines.append(f"plan file: {args.out}  (check it with: etamp validate {args.out})")
    if args.record is not None:
        lines.append(f"recording: {args.record}  (open it with: rerun {args.record})")
    return "\n".join(lines)
