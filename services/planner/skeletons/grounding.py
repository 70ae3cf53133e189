"""One expansion level as a SAS+ task for the search binaries: our own grounder or the planner's translator.

Shared by the batch API (``top_k_skeletons``) and the skeleton producer. ``grounder="auto"``: our own for
K* and the greedy search (explicit-state search does not care; no translator cost) and for small tasks;
the translator for SymK above ``OWN_SAS_MAX_FACTS`` expanded facts, where its multi-valued variables and
mutexes make SymK's BDDs several times smaller (cook 5: 3.7 s instead of 18.7 s of search).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from services.planner.checkpoint import never
from services.planner.pddl.ground import FactIndex, Relaxed
from services.planner.pddl.model import Domain, PddlWarning
from services.planner.pddl.writer import domain_text, planner_goal, problem_text, uses_costs
from services.planner.skeletons.expansion import Expansion
from services.planner.skeletons.sas import Unsupported, write_sas
from services.planner.skeletons.topk import translate

if TYPE_CHECKING:
    from services.planner.skeletons import SymbolicTask

OWN_SAS_MAX_FACTS = 300  # grounder="auto" with SymK: above this many facts, use the translator
GROUNDERS = ("auto", "own", "translator")


@dataclass
class Grounded:
    sas: str | None  # None: see ``error``
    error: str = ""  # "timeout" or the translator's complaint
    grounder: str = "own"
    operators: int | None = None
    fallback: str | None = None  # why our own grounder handed over to the translator
    seconds: float = 0.0


def domain_text_quiet(dom: Domain) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PddlWarning)
        return domain_text(dom)


def ground(
    task: SymbolicTask,
    exp: Expansion,
    guarded: Domain,
    goal_consts: set[str],
    *,
    planner: str,
    grounder: str,
    deadline: float,
    closure: FactIndex | None = None,
    check: Callable[[], None] = never,
) -> Grounded:
    """The SAS+ task of ``guarded`` (the task's domain with the goal guard, maybe with hint constraints)
    over the objects and facts of ``exp``; ``closure``: its delete-relaxed closure, when already known.
    ``check`` is called per binding of our own grounder (a checkpoint raises to stop it at the budget)."""
    t = time.perf_counter()
    small = len(exp.facts.order) <= OWN_SAS_MAX_FACTS
    fallback = None
    if grounder == "own" or (grounder == "auto" and (planner != "symk" or small)):
        try:
            if closure is None:
                closure = Relaxed(guarded, exp.objects, check).closure(exp.facts.order)
            own = write_sas(guarded, exp.objects, exp.facts.order, closure, exp.costs, check)
            return Grounded(own.text, operators=own.operators, seconds=time.perf_counter() - t)
        except Unsupported as exc:
            fallback = str(exc)
    ptext = problem_text(
        task.problem.name or task.name,
        task.domain.name,
        [(o, ty) for o, ty in exp.objects.items() if o not in goal_consts],
        exp.facts.order,
        planner_goal(guarded, task.problem.goal),
        typed=task.domain.typed,
        costs=uses_costs(task.domain),
        numeric=exp.costs.translator_values(guarded, exp.objects, exp.facts),
    )
    translator = "symk" if planner == "greedy" else planner
    sas, why = translate(translator, domain_text_quiet(guarded), ptext, deadline - time.perf_counter())
    return Grounded(sas, why, "translator", fallback=fallback, seconds=time.perf_counter() - t)
