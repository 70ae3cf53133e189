"""Top-k skeletons (paper Sec. IV, Alg. 2): optimistic expansion, top-k action plans, retracing.

>>> task = SymbolicTask.from_files(Path("domains/transport/domain.pddl"),
...                                Path("domains/transport/stream.pddl"), Path("problem.pddl"))
>>> result = top_k_skeletons(task, k=50)
>>> result.status, len(result.skeletons), result.skeletons[0]

The level search starts at the first expansion level at which the goal is reachable in the delete
relaxation (a pure-Python check, no planner call), and raises the level only while fewer than ``k``
distinct skeletons exist. Plans equal up to renaming of optimistic objects or the order of independent
steps count once (:mod:`.equivalence`); when duplicates leave fewer than ``k``, the planner is asked for
more plans at the same level first.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from services.planner.pddl.checks import check_problem
from services.planner.pddl.ground import Relaxed
from services.planner.pddl.model import Domain, PddlWarning, Problem, Stream
from services.planner.pddl.reader import parse_domain, parse_problem, parse_stream_file
from services.planner.pddl.sexpr import PddlSyntaxError, read_source
from services.planner.pddl.writer import domain_text, stop_at_goal
from services.planner.skeleton import Skeleton
from services.planner.skeletons.collect import Collector
from services.planner.skeletons.costs import CostSpec
from services.planner.skeletons.expansion import Expansion
from services.planner.skeletons.grounding import GROUNDERS, OWN_SAS_MAX_FACTS, domain_text_quiet, ground
from services.planner.skeletons.topk import GREEDY, PLANNERS, first_plan, run_sas

__all__ = [
    "OWN_SAS_MAX_FACTS",
    "PLANNERS",
    "PddlSyntaxError",
    "PlannerError",
    "SkeletonResult",
    "SymbolicTask",
    "domain_text_quiet",
    "top_k_skeletons",
]

MAX_REQUEST_FACTOR = 8  # ask the planner for at most k * this many plans per level when deduplicating


def resolve_auto(first_plan_steps: int) -> str:
    """``planner="auto"`` for the batch API: the producer's rule, with SymK where it would plan greedily
    (a batch is a cost-ordered top-k)."""
    from services.planner.skeletons.producer import choose_planner

    choice = choose_planner(first_plan_steps)
    return "symk" if choice == GREEDY else choice


class PlannerError(RuntimeError):
    """The top-k planner crashed or rejected the generated PDDL (not: no plan, not: out of time)."""


@dataclass
class SymbolicTask:
    """A parsed PDDLStream task: domain, stream declarations and problem."""

    name: str
    domain: Domain
    streams: list[Stream]
    problem: Problem
    files: tuple[str, str, str] = ("domain.pddl", "stream.pddl", "problem.pddl")
    min_level: int = 0  # never plan below this expansion level (a family may want deeper expansions)
    warnings: list[str] = field(default_factory=list)
    costs: CostSpec = field(default_factory=CostSpec)  # (:function ...)s, their values, optimistic values
    # stream instances (stream, inputs) evaluated before planning (eager tests: their facts are in the
    # problem's :init), and streams never assumed on optimistic inputs (p_success=0): see Expansion
    settled: frozenset[tuple[str, tuple[str, ...]]] = frozenset()
    concrete_only: frozenset[str] = frozenset()

    def expansion(self, **kw: Any) -> Expansion:
        """The optimistic expansion of this task (``kw``: Expansion's options; ``dead`` adds to settled)."""
        dead = frozenset(kw.pop("dead", ())) | self.settled
        return Expansion(
            self.domain,
            self.streams,
            self.problem,
            dead=dead,
            concrete_only=self.concrete_only,
            cost_spec=self.costs,
            **kw,
        )

    @staticmethod
    def from_files(domain: Path, stream: Path, problem: Path) -> SymbolicTask:
        texts = [read_source(Path(p)) for p in (domain, stream, problem)]
        return SymbolicTask._build(
            *texts, name=Path(problem).stem, files=(str(domain), str(stream), str(problem))
        )

    @staticmethod
    def from_texts(
        domain: str,
        stream: str,
        problem: str,
        *,
        name: str = "task",
        files: tuple[str, str, str] | None = None,
    ) -> SymbolicTask:
        """Parse texts; ``files`` names them in error messages (default ``NAME/domain.pddl``...)."""
        return SymbolicTask._build(
            domain,
            stream,
            problem,
            name=name,
            files=files or (f"{name}/domain.pddl", f"{name}/stream.pddl", f"{name}/problem.pddl"),
        )

    @staticmethod
    def _build(
        domain: str, stream: str, problem: str, *, name: str, files: tuple[str, str, str]
    ) -> SymbolicTask:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", PddlWarning)
            dom = parse_domain(domain, files[0])
            sfile = parse_stream_file(stream, files[1])
            streams = sfile.streams
            prob = parse_problem(problem, files[2])
            dom = check_problem(dom, streams, prob, files, sfile.functions)
            seen: set[str] = set()
            for s in streams:
                if s.name in seen:
                    raise PddlSyntaxError(files[1], 1, f"stream {s.name!r} is declared twice")
                seen.add(s.name)
            domain_text(dom)  # surfaces the cost warnings now, not at planning time
        return SymbolicTask(
            name,
            dom,
            streams,
            prob,
            files,
            costs=CostSpec(functions=sfile.functions),
            warnings=[str(w.message) for w in caught if issubclass(w.category, PddlWarning)],
        )


@dataclass
class SkeletonResult:
    status: str  # "ok" | "unsolvable" | "level-limit" | "timeout"
    skeletons: list[Skeleton]  # distinct, in cost order, index set 0..n-1
    level: int  # expansion level used
    timings: dict[str, float]  # seconds per stage: expansion, topk (incl. ground), retrace, total; ground
    message: str  # human-readable summary / reason
    stats: dict[str, Any] = field(
        default_factory=dict
    )  # objects, facts, stream instances, plans, calls, planner

    def to_json(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "level": self.level,
            "message": self.message,
            "timings": {k: round(v, 4) for k, v in self.timings.items()},
            "stats": self.stats,
            "skeletons": [s.to_json() for s in self.skeletons],
        }


def top_k_skeletons(
    task: SymbolicTask,
    k: int = 50,
    *,
    planner: str = "auto",
    max_level: int = 8,
    timeout_s: float = 60.0,
    fresh_per_level: bool = False,
    grounder: str = "auto",
    merge_equivalent: bool = True,
) -> SkeletonResult:
    """The ``k`` cheapest distinct skeletons of ``task`` (Alg. 2), raising the expansion level up to
    ``max_level``. ``fresh_per_level`` selects the paper's expansion that re-fires every stream at
    every level (more plans equal up to renaming; see :mod:`.expansion`). ``grounder="own"`` writes the
    SAS+ task directly (:mod:`.sas`); ``"translator"`` writes PDDL and runs the planner's translator
    (also the fallback for constructs :mod:`.sas` does not ground); either way the search binary runs
    alone. ``"auto"``: our own for K* (explicit-state search does not care; no translator cost) and for
    small tasks; the translator for SymK on tasks above ``OWN_SAS_MAX_FACTS`` expanded facts, where
    the translator's multi-valued variables and mutexes make SymK's BDDs several times smaller (cook 5:
    3.7 s instead of 18.7 s of search; cook 3: 0.8 s instead of 4 s). On small tasks with fewer than k
    plans, SymK's bidirectional search over the translator's task was seen not to terminate (transport 1);
    over ours it does. ``merge_equivalent``: plans equal up to the order of independent steps count as one
    skeleton (:mod:`.equivalence`; False counts each order apart, as before issue 27)."""
    if grounder not in GROUNDERS:
        raise ValueError(f"unknown grounder {grounder!r}; choose 'auto', 'own' or 'translator'")
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    if planner not in (*PLANNERS, "auto"):
        raise ValueError(f"unknown planner {planner!r}; choose from auto, {', '.join(PLANNERS)}")
    start = time.perf_counter()
    deadline = start + timeout_s
    # "ground" (writing the top-k problem) is part of the top-k stage; reported apart as well
    timings = {"expansion": 0.0, "topk": 0.0, "retrace": 0.0, "total": 0.0, "ground": 0.0}
    stats: dict[str, Any] = {
        "planner_calls": 0,
        "plans": 0,
        "duplicates": 0,
        "extensions": 0,
        "equivalent": 0,
        "loops": 0,
    }
    dom = task.domain
    exp = task.expansion(fresh_per_level=fresh_per_level)
    guarded, goal_consts = stop_at_goal(dom, task.problem.goal, exp.objects, exp.uncertain)
    skeletons: list[Skeleton] = []
    reached_once = False
    exhausted = True  # did the last planner call return fewer plans than asked (all there are)?

    def finish(status: str, message: str) -> SkeletonResult:
        timings["total"] = time.perf_counter() - start
        stats.update(
            objects=len(exp.objects),
            optimistic=exp.optimistic,
            facts=len(exp.facts.order),
            stream_instances=len(exp.instances),
        )
        ranked = [Skeleton(s.steps, s.cost, i, s.level, s.extra) for i, s in enumerate(skeletons)]
        return SkeletonResult(status, ranked, exp.level, timings, message, stats)

    while True:
        t = time.perf_counter()
        reachable = Relaxed(dom, exp.objects).reachable(exp.facts.order, task.problem.goal)
        timings["expansion"] += time.perf_counter() - t
        if reachable and exp.level >= task.min_level:
            reached_once = True
            status, exhausted = _plan_level(
                task,
                exp,
                guarded,
                goal_consts,
                grounder,
                k,
                planner,
                deadline,
                timings,
                stats,
                skeletons,
                merge_equivalent,
            )
            if status == "timeout":
                return finish(
                    "timeout",
                    f"the top-k planner ran out of time ({timeout_s:g} s) at level {exp.level}; "
                    f"{len(skeletons)} skeletons so far",
                )
            if status == "error":
                raise PlannerError(f"{planner} failed at level {exp.level}: {stats.pop('error_message', '')}")
            if len(skeletons) >= k:
                del skeletons[k:]
                return finish(
                    "ok",
                    f"{k} distinct skeletons at level {exp.level} "
                    f"(costs {skeletons[0].cost:g}..{skeletons[-1].cost:g})",
                )
        if exp.level >= max_level:
            if not reached_once:
                return finish(
                    "level-limit",
                    f"the goal is not reachable with streams expanded to level {max_level}; "
                    "raise --max-level",
                )
            return finish(
                "level-limit",
                f"only {len(skeletons)} distinct skeletons up to level {max_level} "
                f"(asked for {k}); raise --max-level",
            )
        if time.perf_counter() > deadline:
            return finish("timeout", f"ran out of time ({timeout_s:g} s) at level {exp.level}")
        t = time.perf_counter()
        fired = exp.next_layer()
        timings["expansion"] += time.perf_counter() - t
        if fired == 0:  # the expansion is complete: no higher level adds anything
            exp.level -= 1
            if not reached_once:
                return finish(
                    "unsolvable",
                    "the goal is unreachable: no sequence of actions achieves it even "
                    "with every stream's optimistic outputs (delete relaxation)",
                )
            if not skeletons:
                return finish(
                    "unsolvable",
                    "the goal is unreachable: the top-k planner proved the fully "
                    "expanded symbolic problem has no plan",
                )
            if not exhausted:
                return finish(
                    "ok",
                    f"only {len(skeletons)} distinct loop-free skeletons among the first "
                    f"{stats['plans']} plans (asked for {k}); the expansion is complete at level {exp.level}",
                )
            return finish(
                "ok",
                f"only {len(skeletons)} distinct skeletons exist (asked for {k}); "
                f"the expansion is complete at level {exp.level}",
            )


def _plan_level(
    task: SymbolicTask,
    exp: Expansion,
    guarded: Domain,
    goal_consts: set[str],
    grounder: str,
    k: int,
    planner: str,
    deadline: float,
    timings: dict[str, float],
    stats: dict[str, Any],
    skeletons: list[Skeleton],
    merge_equivalent: bool = True,
) -> tuple[str, bool]:
    """Collect distinct skeletons at the current level; returns (status, planner exhausted)."""
    grounded = ground(task, exp, guarded, goal_consts, planner=planner, grounder=grounder, deadline=deadline)
    timings["ground"] += grounded.seconds
    timings["topk"] += grounded.seconds
    if grounded.operators is not None:
        stats["ground_operators"] = grounded.operators
    if grounded.fallback:
        stats["translator_fallback"] = grounded.fallback
    if grounded.sas is None:
        if grounded.error == "timeout":
            return "timeout", False
        stats["error_message"] = grounded.error
        return "error", False
    if planner == "symk" or stats.get("planner") is None:
        # a first plan by greedy search: it picks the planner for "auto", and a level without any plan is
        # proved so at once (SymK's top-k search does not stop on it)
        first = first_plan(grounded.sas, deadline - time.perf_counter())
        stats["planner_calls"] += 1
        if first.status == "unsolvable":
            skeletons.clear()
            return "ok", True
        if first.status == "ok" and stats.get("planner") is None:
            stats["planner"] = planner if planner != "auto" else resolve_auto(len(first.plans[0].actions))
    planner = str(stats.get("planner") or planner)
    request = k
    while True:
        remaining = deadline - time.perf_counter()
        if remaining <= 0:
            return "timeout", False
        t = time.perf_counter()
        out = run_sas(planner, grounded.sas, request, remaining)
        timings["topk"] += time.perf_counter() - t
        stats["planner_calls"] += 1
        if out.status == "error" or (out.status == "timeout" and not out.plans):
            stats["error_message"] = out.message
            return out.status, False
        stats["plans_total"] = stats.get("plans_total", 0) + len(out.plans)  # over every request
        t = time.perf_counter()
        # the plans of a higher level or a bigger request include the earlier ones: collect afresh
        collector = Collector(task.domain, merge_equivalent)
        skeletons[:] = collector.add(out.plans, exp)
        stats.update(collector.counts)
        timings["retrace"] += time.perf_counter() - t
        if out.status == "timeout":  # the planner's partial list: every plan cheaper than where it stopped
            return "timeout", False
        exhausted = len(out.plans) < request
        if len(skeletons) >= k or exhausted or request >= k * MAX_REQUEST_FACTOR:
            return "ok", exhausted
        request = min(request * 2, k * MAX_REQUEST_FACTOR)
