"""Write a parsed domain and a (possibly optimistically expanded) problem back to PDDL for the planners."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace

from services.planner.pddl.certainty import Certainty, dependencies
from services.planner.pddl.model import (
    ARITHMETIC,
    TOTAL_COST,
    Action,
    Axiom,
    Domain,
    Formula,
    Predicate,
    TypedList,
    atoms_of,
    cost_expressions,
)
from services.planner.pddl.rewrite import compile_universals, forbid_self_moves
from services.planner.pddl.sexpr import to_text

# requirements FD's translator accepts (it rejects any other, e.g. :numeric-fluents)
TRANSLATOR_REQUIREMENTS = (
    ":strips",
    ":adl",
    ":typing",
    ":negation",
    ":equality",
    ":negative-preconditions",
    ":disjunctive-preconditions",
    ":existential-preconditions",
    ":universal-preconditions",
    ":quantified-preconditions",
    ":conditional-effects",
    ":derived-predicates",
    ":action-costs",
)
COST_FUNCTION_PREFIX = "etamp-cost-"  # per-action cost functions written for the translator (see domain_text)


def _typed(items: TypedList, typed: bool) -> str:
    if not typed:
        return " ".join(n for n, _ in items)
    return " ".join(f"{n} - {t}" for n, t in items)


def uses_costs(dom: Domain) -> bool:
    return any(True for a in dom.actions.values() for _ in cost_expressions(a.effect))


def needs_cost_functions(dom: Domain) -> bool:
    """Do the planners need per-action cost functions (any cost but an integer constant)?"""
    for act in dom.actions.values():
        for e in cost_expressions(act.effect):
            if not (isinstance(e, str) and float(e).is_integer()):
                return True
    return False


def cost_variables(act: Action) -> tuple[str, ...]:
    """The variables an action's cost depends on, in order of first appearance."""
    out: list[str] = []

    def walk(e: Formula | str) -> None:
        if isinstance(e, str):
            if e.startswith("?") and e not in out:
                out.append(e)
        elif e:
            for x in e[1:]:
                walk(x)

    for e in cost_expressions(act.effect):
        walk(e)
    return tuple(out)


def _without_costs(eff: Formula) -> Formula:
    if isinstance(eff, tuple) and eff and eff[0] == "and":
        return ("and", *(_without_costs(e) for e in eff[1:] if not _is_cost(e)))
    return ("and",) if _is_cost(eff) else eff


def _is_cost(e: object) -> bool:
    return isinstance(e, tuple) and len(e) == 3 and e[0] == "increase" and tuple(e[1]) == (TOTAL_COST,)


def _cost_effect(act: Action) -> Formula:
    """The effect written for the translator: the action's cost as one function term over the variables it
    depends on (values written into the problem by the cost model), so that function terms of optimistic
    objects, arithmetic and fractional values all reach the planner as plain integers."""
    cvars = cost_variables(act)
    term = (COST_FUNCTION_PREFIX + act.name, *cvars)
    return ("and", *_without_costs(act.effect)[1:], ("increase", (TOTAL_COST,), term))


def domain_text(dom: Domain) -> str:
    typed = dom.typed
    costs, functions = uses_costs(dom), needs_cost_functions(dom)
    out = [f"(define (domain {dom.name})"]
    reqs = {r for r in dom.requirements if r in TRANSLATOR_REQUIREMENTS} | {":strips"}
    if typed:
        reqs.add(":typing")
    if costs:
        reqs.add(":action-costs")
    out.append(f"  (:requirements {' '.join(sorted(reqs))})")
    if typed:
        out.append("  (:types " + " ".join(f"{t} - {p}" for t, p in dom.types.items() if t != "object") + ")")
    if dom.constants:
        out.append(f"  (:constants {_typed(dom.constants, typed)})")
    preds = " ".join(
        f"({p.name} {_typed(p.params, typed)})".replace(" )", ")") for p in dom.predicates.values()
    )
    out.append(f"  (:predicates {preds})")
    if costs:
        decls = ["(total-cost) - number"]
        if functions:
            for act in dom.actions.values():
                if any(True for _ in cost_expressions(act.effect)):
                    types = dict(act.params)
                    params = tuple((v, types.get(v, "object")) for v in cost_variables(act))
                    decls.append(
                        f"({COST_FUNCTION_PREFIX}{act.name} {_typed(params, typed)})".replace(" )", ")")
                        + " - number"
                    )
        out.append(f"  (:functions {' '.join(decls)})")
    for ax in dom.axioms:
        head = f"({ax.name} {_typed(ax.params, typed)})".replace(" )", ")")
        out.append(f"  (:derived {head} {to_text(ax.body)})")
    for act in dom.actions.values():
        effect = (
            _cost_effect(act) if functions and any(True for _ in cost_expressions(act.effect)) else act.effect
        )
        out.append(f"  (:action {act.name} :parameters ({_typed(act.params, typed)})")
        out.append(f"    :precondition {to_text(act.precondition)}")
        out.append(f"    :effect {to_text(effect)})")
    out.append(")")
    return "\n".join(out) + "\n"


def problem_text(
    name: str,
    domain: str,
    objects: Iterable[tuple[str, str]],
    init: Iterable[Formula],
    goal: Formula,
    *,
    typed: bool,
    costs: bool,
    numeric: Iterable[str] = (),
) -> str:
    """``numeric``: ``(= (f ...) N)`` lines (the per-action cost values of :func:`domain_text`)."""
    objs = " ".join(f"{o} - {t}" if typed else o for o, t in objects)
    facts = [to_text(f) for f in init]
    if costs:
        facts.append("(= (total-cost) 0)")
        facts.extend(numeric)
    out = [f"(define (problem {name}) (:domain {domain})", f"  (:objects {objs})", "  (:init"]
    out.extend(f"    {f}" for f in facts)
    out.append("  )")
    out.append(f"  (:goal {to_text(goal)})")
    if costs:
        out.append("  (:metric minimize (total-cost))")
    out.append(")")
    return "\n".join(out) + "\n"


GOAL_REACHED = "etamp-goal-reached"  # the guard: no action applies once it holds
GOAL_MAYBE = "etamp-goal-maybe"  # the goal holds optimistically (only when it may rest on a test)
GOAL_STALE = "etamp-goal-stale"  # the last action started where the goal already held optimistically
PLAN_END = "etamp-plan-end"  # the planners' goal when GOAL_MAYBE exists
AGAIN_SUFFIX = "--etamp-again"  # the copy of an action that applies where the goal holds optimistically


def base_action(name: str) -> str:
    """The domain's action behind a planner's action name (undoes :data:`AGAIN_SUFFIX`)."""
    return name.removesuffix(AGAIN_SUFFIX)


def stop_at_goal(
    dom: Domain, goal: Formula, objects: dict[str, str], uncertain: set[str] | frozenset[str] = frozenset()
) -> tuple[Domain, set[str]]:
    """The domain the planners see: no action applies once the goal holds (a derived predicate guards every
    precondition). Without it, the top-k list fills with "reach the goal, then keep moving" plans: each
    cheaper plan extended by actions after the goal already holds. The goal's objects become constants of
    the written domain (a domain formula may only name constants); returns the copy and those names.

    When the goal depends on ``uncertain`` predicates (facts a test stream certifies, see
    :mod:`.certainty`), the guard is the goal holding *for certain*, and planning may go on from a state
    where it holds only optimistically, but then it must leave such states before it may end (a plan
    that ends where it could have ended earlier adds nothing): every action gets a copy for states where
    the goal holds optimistically (:data:`AGAIN_SUFFIX`) that marks the plan stale, and the planners'
    goal is :data:`PLAN_END` (see :func:`planner_goal`). Also applied: :func:`forbid_self_moves` and
    :func:`compile_universals`."""
    names = {t for a in atoms_of(goal) for t in a[1:] if not t.startswith("?")}
    names |= _equality_terms(goal)
    consts = dict(dom.constants)
    for n in sorted(names):
        if n not in consts and n in objects:
            consts[n] = objects[n]
    dom = forbid_self_moves(dom)
    at_risk = set(uncertain) & dependencies(dom, goal)
    preds = {**dom.predicates, GOAL_REACHED: Predicate(GOAL_REACHED, ())}
    if not at_risk:
        guard = ("not", (GOAL_REACHED,))
        actions = {
            n: Action(a.name, a.params, ("and", guard, a.precondition), a.effect)
            for n, a in dom.actions.items()
        }
        axioms = (*dom.axioms, Axiom(GOAL_REACHED, (), goal))
    else:
        cert = Certainty(dom, at_risk)
        sure_goal = cert.sure(goal)
        preds.update(cert.predicates)
        for p in (GOAL_MAYBE, GOAL_STALE, PLAN_END):
            preds[p] = Predicate(p, ())
        reached, maybe, stale = ("not", (GOAL_REACHED,)), (GOAL_MAYBE,), (GOAL_STALE,)
        actions = {}
        for n, a in dom.actions.items():
            actions[n] = Action(
                a.name,
                a.params,
                ("and", reached, ("not", maybe), a.precondition),
                ("and", a.effect, ("not", stale)),
            )
            actions[n + AGAIN_SUFFIX] = Action(
                a.name + AGAIN_SUFFIX,
                a.params,
                ("and", reached, maybe, a.precondition),
                ("and", a.effect, stale),
            )
        axioms = (
            *dom.axioms,
            *cert.axioms,
            Axiom(GOAL_REACHED, (), sure_goal),
            Axiom(GOAL_MAYBE, (), goal),
            Axiom(PLAN_END, (), ("and", maybe, ("not", stale))),
        )
    new = replace(dom, constants=tuple(consts.items()), predicates=preds, actions=actions, axioms=axioms)
    return compile_universals(new), set(consts) - {n for n, _ in dom.constants}


def planner_goal(guarded: Domain, goal: Formula) -> Formula:
    """The goal to write with a domain from :func:`stop_at_goal`."""
    return (PLAN_END,) if PLAN_END in guarded.predicates else goal


def _equality_terms(f: Formula) -> set[str]:
    out: set[str] = set()
    if isinstance(f, tuple) and f:
        if f[0] == "=":
            out |= {t for t in f[1:] if isinstance(t, str) and not t.startswith("?")}
        else:
            for x in f[1:]:
                out |= _equality_terms(x) if isinstance(x, tuple) else set()
    return out


__all__ = [
    "ARITHMETIC",
    "GOAL_REACHED",
    "PLAN_END",
    "base_action",
    "domain_text",
    "planner_goal",
    "problem_text",
    "stop_at_goal",
    "uses_costs",
]
