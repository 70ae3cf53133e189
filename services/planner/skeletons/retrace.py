"""Retracing (paper eq. 10-11) from the provenance record, and canonical names for deduplication.

Eq. (10) recovers a skeleton by solving one more planning problem per action plan with streams as extra
operators and the plan's action order as goal (eq. 11). The expansion already knows which stream instance
produced every optimistic object and certified every fact, so the same skeleton comes out of a walk over
the plan's states: before each action, schedule the producer of every optimistic object it consumes, then
the certifier of every fact its precondition relies on in the state it is applied in (following derived
predicates, negation and quantifiers: :mod:`.support`); after the last action, what the goal relies on
in the final state. Scheduling an instance first schedules what its own inputs and ``:domain`` need.
Each stream step appears once, right before its first consumer, as in eq. (12); rules are followed but are
never steps (nothing evaluates them).

Placeholders are then renamed by first appearance (``#p1``, ``#g1``, ``#q1``, ``#t1``, ``#t2``...), so two
plans that are equal up to a renaming of optimistic objects give the same skeleton.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from services.planner.pddl.ground import Fact
from services.planner.pddl.model import Domain, Formula, Stream
from services.planner.pddl.writer import base_action
from services.planner.skeleton import ActionStep, Skeleton, Step, StreamStep
from services.planner.skeletons.expansion import Expansion, StreamInstance
from services.planner.skeletons.support import Support
from services.planner.skeletons.topk import ActionPlan


def _support_for(exp: Expansion, domain: Domain) -> Support:
    """One :class:`Support` per expansion state and domain (plans of one level share it)."""
    key = (id(domain), len(exp.facts.order), len(exp.objects))
    cached: tuple[tuple[int, int, int], Support] | None = exp.__dict__.get("_support")
    if cached is None or cached[0] != key:
        cached = exp.__dict__["_support"] = (key, Support(domain, exp.facts, exp.certifier, exp.objects))
    return cached[1]


def _prerequisites(exp: Expansion) -> Callable[[StreamInstance], tuple[StreamInstance, ...]]:
    """``inst -> instances to schedule before it``: the producers of its inputs, then the certifiers of its
    ``:domain`` facts (a test a generator needs, a rule's inputs); memoised on the expansion."""
    memo: dict[int, tuple[StreamInstance, ...]] = exp.__dict__.setdefault("_prerequisites", {})
    streams: dict[str, Stream] = {s.name: s for s in exp.streams}

    def get(inst: StreamInstance) -> tuple[StreamInstance, ...]:
        out = memo.get(id(inst))
        if out is None:
            before = [exp.producer[x] for x in inst.inputs if x in exp.producer]
            stream = streams.get(inst.stream)
            if stream is not None:
                env = dict(zip(stream.inputs, inst.inputs, strict=True))
                for atom in stream.domain:
                    fact = (atom[0], *(env.get(t, t) for t in atom[1:]))
                    if fact in exp.certifier and exp.certifier[fact] not in before:
                        before.append(exp.certifier[fact])
            out = memo[id(inst)] = tuple(before)
        return out

    return get


def retrace(plan: ActionPlan, exp: Expansion, domain: Domain, goal: Formula | None = None) -> list[Step]:
    """The stream and action steps of ``plan``; ``goal`` (default: the problem's) adds what the goal
    relies on after the last action."""
    sup = _support_for(exp, domain)
    prerequisites = _prerequisites(exp)
    steps: list[Step] = []
    done: set[int] = set()  # id() of instances already scheduled

    def schedule(inst: StreamInstance) -> None:
        if id(inst) in done:
            return
        done.add(id(inst))
        for before in prerequisites(inst):
            schedule(before)
        if not inst.is_rule:
            steps.append(StreamStep(inst.stream, inst.inputs, inst.outputs))

    def relied_on(facts: Iterable[Fact] | None) -> None:
        for fact in facts or ():
            schedule(exp.certifier[fact])

    state = sup.initial(exp.problem.init)
    for name, args in plan.actions:
        name = base_action(name)
        for a in args:
            if a in exp.producer:
                schedule(exp.producer[a])
        act = domain.actions.get(name)
        if act is not None:
            env = {v: a for (v, _), a in zip(act.params, args, strict=False)}
            relied_on(sup.precondition(state, act, args, env))
            state = sup.successor(state, act, args, env)
        steps.append(ActionStep(name, args))
    relied_on(sup.of(state, exp.problem.goal if goal is None else goal, {}))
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
            out.append(
                StreamStep(
                    st.stream, tuple(rename(x) for x in st.inputs), tuple(rename(x) for x in st.outputs)
                )
            )
        else:
            out.append(ActionStep(st.action, tuple(rename(x) for x in st.args)))
    return tuple(out)


def skeleton_of(plan: ActionPlan, exp: Expansion, domain: Domain, level: int) -> Skeleton:
    return Skeleton(canonical(retrace(plan, exp, domain), exp), exp.costs.skeleton_cost(plan.cost), 0, level)
