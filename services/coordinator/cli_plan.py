"""``etamp plan FAMILY ...`` or ``etamp plan --package MODULE --problem P.pddl --values V.json``: plan one
task end to end and write a plan file anyone can replay."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from domains.families import FAMILIES as BUILT_IN
from domains.families import SCENE_FAMILIES as FAMILIES
from domains.plan_json import action_text
from services import strict_json
from services.coordinator.job import JobOutcome, JobParams, plain_job_spec, task_field
from services.errors import CliError

if TYPE_CHECKING:
    from services.coordinator.spec import JobSpec

PLANNER_CHOICES = ("auto", "symk", "kstar", "greedy")  # services.planner.skeletons.producer.CHOICES


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "family", nargs="?", choices=FAMILIES, help="task family (custom: --scene FILE); or --package"
    )
    p.add_argument(
        "--package",
        default=None,
        metavar="MODULE",
        help="a domain package (an importable module, see domains/package.py), with --problem and --values",
    )
    p.add_argument("--problem", type=Path, default=None, help="the PDDL problem of --package")
    p.add_argument(
        "--problem-name",
        default=None,
        metavar="NAME",
        help="a problem of --package's PROBLEMS (Python (init, goal), made with --seed) instead of --problem",
    )
    p.add_argument(
        "--values",
        type=Path,
        default=None,
        help="JSON object: the concrete values of the problem's objects (default: none)",
    )
    p.add_argument(
        "--bodies",
        type=int,
        default=None,
        help="number of bodies: "
        + ", ".join(
            f"{f.name} {f.min_bodies}-{f.max_bodies} (default {f.default_bodies})"
            for f in BUILT_IN.values()
            if not f.fixed_bodies
        ),
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="scene instance of the family, or the seed of --problem-name's function (default 0)",
    )
    p.add_argument("--search-seed", type=int, default=0, help="seed of the search (default 0)")
    p.add_argument("--scene", type=Path, help="scene JSON for the custom family")
    p.add_argument(
        "--k",
        type=int,
        default=50,
        help="size of the first top-k batch of skeletons; more follow on demand (default 50)",
    )
    p.add_argument(
        "--max-skeletons",
        type=int,
        default=None,
        help="produce at most this many skeletons (default: no ceiling; --max-skeletons equal to --k is "
        "the paper's fixed top-k)",
    )
    p.add_argument("--budget", type=float, default=60.0, help="wall-clock budget in seconds (default 60)")
    p.add_argument(
        "--stop", choices=("first", "budget"), default="first", help="first plan, or best within the budget"
    )
    p.add_argument(
        "--planner",
        choices=PLANNER_CHOICES,
        default="auto",
        help="skeleton planner: auto (default: K* for short plans, SymK for longer ones, randomized greedy "
        "plans for very long ones), symk, kstar or greedy",
    )
    p.add_argument(
        "--optimistic-value",
        action="append",
        default=[],
        metavar="FUNCTION=VALUE",
        help="the value a cost function takes before the streams run (over optimistic objects); default: "
        "the package's opt_fn, else 1; repeatable",
    )
    p.add_argument(
        "--in-flight", type=int, default=None, help="playouts in flight (default: evaluator capacity)"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=0,
        help="0 (default): evaluate streams in this process; N: start N local worker processes",
    )
    p.add_argument(
        "--connect", default=None, help="use the workers reachable at a Zenoh router, e.g. tcp/host:7447"
    )
    p.add_argument("--deployment", default="default", help="deployment name of the workers (with --connect)")
    p.add_argument("--out", type=Path, default=None, help="write the plan file here (JSON)")
    p.add_argument("--record", type=Path, default=None, help="write a Rerun recording (.rrd) here")
    p.add_argument(
        "--view",
        action="store_true",
        help="watch the job live in the native Rerun viewer (served from this process; with --record "
        "the file is written too); the command ends when the viewer is closed",
    )
    p.add_argument(
        "--viewer",
        default=None,
        metavar="CMD",
        help="the viewer command for --view (default: the rerun-sdk wheel's rerun), e.g. "
        "'rerun --memory-limit 2GB'",
    )
    p.add_argument("--json", action="store_true", help="print the outcome as JSON instead of a summary")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress")


def package_task(args: argparse.Namespace) -> dict[str, Any]:
    """The task of ``--package MODULE --problem P.pddl [--values V.json]`` or ``--package MODULE
    --problem-name NAME [--seed N]``; a CliError says what is missing."""
    if args.family is not None:
        raise CliError("give either a task family or --package MODULE, not both")
    name = getattr(args, "problem_name", None)
    if name is not None:
        if args.problem is not None or args.values is not None:
            raise CliError("--problem-name brings its own problem and values: drop --problem and --values")
        return {"family": "package", "package": args.package, "problem_name": name, "seed": args.seed}
    if args.problem is None:
        raise CliError(
            "--package needs --problem P.pddl (a PDDL problem of that domain) or --problem-name NAME "
            "(a problem of its PROBLEMS)"
        )
    try:
        problem = args.problem.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise CliError(f"cannot read --problem {args.problem}: {exc}") from exc
    values: Any = {}
    if args.values is not None:
        try:
            values = strict_json.loads(args.values.read_bytes())
        except (OSError, strict_json.JsonInputError) as exc:
            where = ".".join(str(p) for p in getattr(exc, "path", []))
            raise CliError(
                f"cannot read --values {args.values}: {where + ': ' if where else ''}{exc}"
            ) from exc
        if not isinstance(values, dict):
            raise CliError(f"--values {args.values} must hold a JSON object (object name -> value)")
    return {"family": "package", "package": args.package, "problem": problem, "values": values}


def job_spec(args: argparse.Namespace) -> JobSpec | JobParams:
    """The job these flags describe; a bad value is a CliError naming the flag. Plain data when it is
    certainly valid (services.coordinator.job: no pydantic), else the service's JobSpec model (a custom
    scene, or a value its messages are needed for)."""
    task: dict[str, Any]
    if getattr(args, "package", None) is not None:
        task = package_task(args)
    elif args.family is None:
        raise CliError("name a task family (transport, cook, regrasp, custom) or give --package MODULE")
    elif args.problem is not None or args.values is not None or getattr(args, "problem_name", None):
        raise CliError("--problem, --problem-name and --values go with --package MODULE")
    elif args.family == "custom":
        if args.scene is None:
            raise CliError("the custom family needs --scene FILE (a scene JSON; `GET /tasks` has its schema)")
        try:  # the service's strict JSON rule: no NaN/Infinity, no duplicate keys (services.strict_json)
            task = {"family": "custom", "scene": strict_json.loads(args.scene.read_bytes())}
        except (OSError, strict_json.JsonInputError) as exc:
            where = ".".join(str(p) for p in getattr(exc, "path", []))
            raise CliError(f"cannot read scene {args.scene}: {where + ': ' if where else ''}{exc}") from exc
    else:
        task = {"family": args.family, "seed": args.seed}
        fam = BUILT_IN[args.family]
        if not fam.fixed_bodies:
            task["bodies"] = args.bodies if args.bodies is not None else fam.default_bodies
        elif args.bodies not in (None, fam.min_bodies):
            count = "one body" if fam.min_bodies == 1 else f"{fam.min_bodies} bodies"
            raise CliError(f"{fam.name} has exactly {count}; drop --bodies")
    from services.coordinator.cli_skeletons import parse_optimistic_values

    optimistic = parse_optimistic_values(getattr(args, "optimistic_value", None) or [])
    fields: dict[str, Any] = {
        "k": args.k,
        "budget_s": args.budget,
        "stop": args.stop,
        "seed": args.search_seed,
        "in_flight": args.in_flight,
        "max_skeletons": args.max_skeletons,
        "optimistic_values": optimistic,
    }
    plain = plain_job_spec(task, **fields)
    if plain is not None:
        return plain
    from pydantic import ValidationError

    from services.coordinator.spec import JobSpec

    try:
        return JobSpec(task=task, **fields)
    except ValidationError as exc:
        flags = {
            "k": "--k",
            "budget_s": "--budget",
            "bodies": "--bodies",
            "in_flight": "--in-flight",
            "max_skeletons": "--max-skeletons",
            "package": "--package",
            "problem": "--problem",
            "values": "--values",
            "problem_name": "--problem-name",
            "optimistic_values": "--optimistic-value",
        }
        parts = []
        for err in exc.errors():
            loc = [str(p) for p in err["loc"]]
            if loc[:3] == ["task", "custom", "scene"]:  # a field of the scene file
                where = ".".join(loc[3:])
                parts.append(f"scene {args.scene}: {where + ': ' if where else ''}{err['msg']}")
                continue
            field = loc[-1] if loc else "?"
            parts.append(f"{flags.get(field, field)}: {err['msg']}")
        raise CliError("; ".join(parts)) from exc


def run(args: argparse.Namespace) -> int:
    from services.coordinator.evaluator_factory import evaluator_factory
    from services.coordinator.pipeline import run_pipeline

    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(message)s")
    spec = job_spec(args)
    if args.workers < 0:
        raise CliError("--workers must be >= 0")
    if args.viewer is not None and not args.view:
        raise CliError("--viewer is the viewer command of --view; add --view")
    job = check_task(spec, problem_file=str(args.problem) if args.problem is not None else None)
    packages = list(job.worker_packages)
    recorder = _open_recorder(args.record, spec, live=args.view)
    with contextlib.ExitStack() as stack:
        viewer = None
        if args.view:
            from services.recording.native import ViewerUnavailable, watch  # rerun: only when asked for

            if recorder.live_url is None:
                raise CliError("the recording could not be served live (see the warning above); drop --view")
            try:
                viewer = stack.enter_context(watch(recorder.live_url, args.viewer))
            except ViewerUnavailable as exc:
                recorder.close()
                raise CliError(str(exc)) from None
        try:
            with evaluator_factory(
                workers=args.workers, connect=args.connect, deployment=args.deployment, packages=packages
            ) as factory:
                outcome = run_pipeline(
                    spec,
                    factory,
                    planner=args.planner,
                    recorder=recorder,
                    progress=_log_progress if args.verbose else None,
                    prepared=job,
                )
        finally:
            if recorder is not None:
                recorder.close()
        if args.out is not None:
            args.out.write_text(
                json.dumps(outcome.plan if outcome.plan is not None else _failed_plan(outcome), indent=1)
            )
        if args.json:
            print(outcome_json(outcome))
        else:
            print(summary(outcome, args), flush=True)
        if viewer is not None:
            viewer.wait()  # the live server lives in this process: it serves the viewer until it is closed
    return 0 if outcome.status == "succeeded" else 1


def check_task(spec: JobSpec | JobParams, problem_file: str | None = None) -> Any:
    """The prepared task (services.coordinator.problem.PreparedJob); bad input is exit 2 with its message
    before anything starts (a job that cannot run, exit 1, is for tasks that are well formed but have no
    plan). ``problem_file`` names --problem in messages."""
    from services.coordinator.problem import JobInputError, prepare

    try:
        return prepare(spec.task, spec.optimistic_values, problem_file=problem_file)
    except JobInputError as exc:
        raise CliError(f"invalid task: {exc}") from None


def _open_recorder(path: Path | None, spec: JobSpec | JobParams, *, live: bool = False) -> Any:
    if path is None and not live:
        return None
    from services.recording import JobRecording

    job_id = f"plan-{task_field(spec.task, 'family')}-{task_field(spec.task, 'seed', 0)}-{spec.seed}"
    return JobRecording(path, job_id=job_id, live=live)


def _log_progress(p: dict[str, Any]) -> None:
    logging.info("progress: %s", {k: v for k, v in p.items() if v is not None})


def outcome_json(outcome: JobOutcome) -> str:
    """The outcome as ``--json`` prints it (pydantic's JSON, as the service's; imported only for it)."""
    from pydantic import TypeAdapter

    return TypeAdapter(JobOutcome).dump_json(outcome, indent=1).decode()


def _failed_plan(outcome: JobOutcome) -> dict[str, Any]:
    return {"status": outcome.status, "reason": outcome.reason, "stats": outcome.stats, "actions": []}


def summary(outcome: JobOutcome, args: argparse.Namespace) -> str:
    st = outcome.stats
    sk = st.get("skeleton_stage", {})
    se = st.get("search", {})
    lines = [f"status: {outcome.status}" + (f" ({outcome.reason})" if outcome.reason else "")]
    if sk:
        first = sk.get("first_skeleton_s")
        lines.append(
            f"skeletons: {sk.get('produced')} produced by {sk.get('planner')} ({sk.get('planner_calls')} "
            f"planner calls, {sk.get('planner_s', 0):.2f} s), the first after {first:.2f} s"
            if isinstance(first, float) and first >= 0
            else f"skeletons: none ({sk.get('exhausted') or 'no plan'})"
        )
    if se:
        lines.append(
            f"search: {se.get('iterations')} iterations, {se.get('tree_nodes')} nodes, "
            f"{se.get('evaluations')} evaluations ({se.get('cache_hits')} cached), "
            f"{se.get('skeletons_tried')} skeletons tried, {se.get('elapsed_s', 0):.2f} s"
        )
    if outcome.plan is not None:
        plan = outcome.plan
        lines.append(
            f"plan: {len(plan['actions'])} actions, cost {plan['cost']:.3f}, total {plan['time_s']:.2f} s"
        )
        for i, a in enumerate(plan["actions"], 1):
            lines.append(f"  {i:2d}. {action_text(a)}")
    if args.out is not None:
        lines.append(f"plan file: {args.out}  (check it with: etamp validate {args.out})")
    if args.record is not None:
        lines.append(f"recording: {args.record}  (open it with: rerun {args.record})")
    return "\n".join(lines)
