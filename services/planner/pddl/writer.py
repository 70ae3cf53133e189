"""Write a parsed domain and a (possibly optimistically expanded) problem back to PDDL for the planners."""

from __future__ import annotations

import warnings
from collections.abc import Iterable

from services.planner.pddl.model import Domain, Formula, PddlWarning, TypedList
from services.planner.pddl.sexpr import to_text


def _typed(items: TypedList, typed: bool) -> str:
    if not typed:
        return " ".join(n for n, _ in items)
    return " ".join(f"{n} - {t}" for n, t in items)


def _is_number(s: object) -> bool:
    try:
        float(str(s))
    except ValueError:
        return False
    return True


def _costs_constant(effect: Formula, action: str) -> Formula:
    """``(increase (total-cost) (Distance ?a ?b))`` -> ``(increase (total-cost) 1)``: stream-computed
    costs are unknown before the streams run, and the planners need numbers."""
    if not isinstance(effect, tuple) or not effect:
        return effect
    if effect[0] == "increase" and len(effect) == 3 and effect[1] == ("total-cost",):
        if not _is_number(effect[2]):
            warnings.warn(f"action {action}: cost {to_text(effect[2])} is not a number; the skeleton planner uses 1",
                          PddlWarning, stacklevel=3)
            return ("increase", ("total-cost",), "1")
        return effect
    return tuple(_costs_constant(e, action) if isinstance(e, tuple) else e for e in effect)


def uses_costs(dom: Domain) -> bool:
    return any("total-cost" in to_text(a.effect) for a in dom.actions.values())


def domain_text(dom: Domain) -> str:
    typed = dom.typed
    out = [f"(define (domain {dom.name})"]
    reqs = set(dom.requirements) | {":strips"}
    if typed:
        reqs.add(":typing")
    if uses_costs(dom):
        reqs.add(":action-costs")
    out.append(f"  (:requirements {' '.join(sorted(reqs))})")
    if typed:
        out.append("  (:types " + " ".join(f"{t} - {p}" for t, p in dom.types.items() if t != "object") + ")")
    if dom.constants:
        out.append(f"  (:constants {_typed(dom.constants, typed)})")
    preds = " ".join(f"({p.name} {_typed(p.params, typed)})".replace(" )", ")") for p in dom.predicates.values())
    out.append(f"  (:predicates {preds})")
    if uses_costs(dom):
        out.append("  (:functions (total-cost) - number)")
    for ax in dom.axioms:
        out.append(f"  (:derived ({ax.name} {_typed(ax.params, typed)}) {to_text(ax.body)})")
    for act in dom.actions.values():
        out.append(f"  (:action {act.name} :parameters ({_typed(act.params, typed)})")
        out.append(f"    :precondition {to_text(act.precondition)}")
        out.append(f"    :effect {to_text(_costs_constant(act.effect, act.name))})")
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
) -> str:
    objs = " ".join(f"{o} - {t}" if typed else o for o, t in objects)
    facts = [to_text(f) for f in init]
    if costs:
        facts.append("(= (total-cost) 0)")
    out = [f"(define (problem {name}) (:domain {domain})", f"  (:objects {objs})", "  (:init"]
    out.extend(f"    {f}" for f in facts)
    out.append("  )")
    out.append(f"  (:goal {to_text(goal)})")
    if costs:
        out.append("  (:metric minimize (total-cost))")
    out.append(")")
    return "\n".join(out) + "\n"


GOAL_REACHED = "etamp-goal-reached"


def stop_at_goal(dom: Domain, goal: Formula, objects: dict[str, str]) -> tuple[Domain, set[str]]:
    """A copy of ``dom`` in which no action applies once the goal holds (a derived predicate guards every
    precondition). Without it, the top-k list fills with "reach the goal, then keep moving" plans: each
    cheaper plan extended by actions after the goal already holds. The goal's objects become constants of
    the written domain (a domain formula may only name constants); returns the copy and those names."""
    from dataclasses import replace

    from services.planner.pddl.model import Action, Axiom, Predicate, _atoms

    names = {t for a in _atoms(goal) for t in a[1:] if not t.startswith("?")}
    names |= _equality_terms(goal)
    consts = dict(dom.constants)
    for n in sorted(names):
        if n not in consts and n in objects:
            consts[n] = objects[n]
    guard = ("not", (GOAL_REACHED,))
    actions = {n: Action(a.name, a.params, ("and", guard, a.precondition), a.effect) for n, a in dom.actions.items()}
    preds = {**dom.predicates, GOAL_REACHED: Predicate(GOAL_REACHED, ())}
    new = replace(dom, constants=tuple(consts.items()), predicates=preds, actions=actions,
                  axioms=(*dom.axioms, Axiom(GOAL_REACHED, (), goal)))
    return new, set(consts) - {n for n, _ in dom.constants}


def _equality_terms(f: Formula) -> set[str]:
    out: set[str] = set()
    if isinstance(f, tuple) and f:
        if f[0] == "=":
            out |= {t for t in f[1:] if isinstance(t, str) and not t.startswith("?")}
        else:
            for x in f[1:]:
                out |= _equality_terms(x) if isinstance(x, tuple) else set()
    return out
