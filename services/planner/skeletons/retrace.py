"""Retracing (paper eq. 10-11) from the provenance record, and canonical names for deduplication.

Eq. (10) recovers a skeleton by solving one more planning problem per action plan with streams as extra
operators and the plan's action order as goal (eq. 11). The expansion already knows which stream instance
produced every optimistic object and certified every fact, so the same skeleton comes out of a walk over
the plan: before each action, schedule the producer of every optimistic object it consumes (and of every
stream-certified fact its precondition names, e.g. test streams), producers of a stream's inputs first.
Each stream step appears once, right before its first consumer, as in eq. (12).

Placeholders are then renamed by first appearance (``#p1``, ``#g1``, ``#q1``, ``#t1``, ``#t2``...), so two
plans that are equal up to a renaming of optimistic objects give the same skeleton.
"""

from __future__ import annotations

from services.planner.pddl.model import Domain, Formula
from services.planner.skeleton import ActionStep, Skeleton, Step, StreamStep
from services.planner.skeletons.expansion import Expansion, StreamInstance
from services.planner.skeletons.topk import ActionPlan


def _certified_atoms(pre: Formula, env: dict[str, str], exp: Expansion) -> list[tuple[str, ...]]:
    """Ground atoms in the positive, quantifier-free part of a precondition that a stream certified."""
    out: list[tuple[str, ...]] = []
    if not isinstance(pre, tuple) or not pre:
        return out
    head = pre[0]
    if head == "and":
        for p in pre[1:]:
            out += _certified_atoms(p, env, exp)
    elif head in ("not", "or", "exists", "forall", "imply", "="):
        return out
    else:
        fact = (head, *(env.get(t, t) for t in pre[1:]))
        if fact in exp.certifier:
            out.append(fact)
    return out


def retrace(plan: ActionPlan, exp: Expansion, domain: Domain) -> list[Step]:
    steps: list[Step] = []
    done: set[int] = set()  # id() of instances already scheduled

    def schedule(inst: StreamInstance) -> None:
        if id(inst) in done:
            return
        for x in inst.inputs:  # recursively: producers of the inputs come first
            if x in exp.producer:
                schedule(exp.producer[x])
        done.add(id(inst))
        steps.append(StreamStep(inst.stream, inst.inputs, inst.outputs))

    for name, args in plan.actions:
        act = domain.actions.get(name)
        for a in args:
            if a in exp.producer:
                schedule(exp.producer[a])
        if act is not None:
            env = {v: a for (v, _), a in zip(act.params, args, strict=False)}
            for fact in _certified_atoms(act.precondition, env, exp):
                schedule(exp.certifier[fact])
        steps.append(ActionStep(name, args))
    return steps


def canonical(steps: list[Step], exp: Expansion) -> tuple[Step, ...]:
    """Rename optimistic objects ``#<stem><n>`` in order of first appearance (n counts per stem)."""
    names: dict[str, str] = {}
    counts: dict[str, int] = {}

    def rename(x: str) -> str:
        if x not in exp.producer:
            return x
        if x not in names:
            s = exp.display.get(x, "o")
            counts[s] = counts.get(s, 0) + 1
            names[x] = f"#{s}{counts[s]}"
        return names[x]

    out: list[Step] = []
    for st in steps:
        if isinstance(st, StreamStep):
            out.append(StreamStep(st.stream, tuple(rename(x) for x in st.inputs), tuple(rename(x) for x in st.outputs)))
        else:
            out.append(ActionStep(st.action, tuple(rename(x) for x in st.args)))
    return tuple(out)


def skeleton_of(plan: ActionPlan, exp: Expansion, domain: Domain, level: int) -> Skeleton:
    return Skeleton(canonical(retrace(plan, exp, domain), exp), plan.cost, 0, level)
