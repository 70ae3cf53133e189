"""Loopless plans: an action plan that visits a symbolic state twice is a costlier copy of a loop-free one.

Both planners enumerate plans with loops (SymK's ``simple=true`` search cannot stop while fewer than k
loopless plans exist: there are infinitely many with loops), so plans are simulated here and those that
revisit a state are dropped, the same way for both. The families' domains are loop-free by construction
(``Visited``, ``CanMove``); this matters for PDDLStream domains written elsewhere.
"""

from __future__ import annotations

from services.planner.pddl.certainty import fluent_predicates
from services.planner.pddl.ground import Relaxed
from services.planner.pddl.model import Domain, Formula, variables
from services.planner.pddl.writer import base_action
from services.planner.skeletons.topk import ActionPlan

Fact = tuple[str, ...]
State = frozenset[Fact]  # the fluent atoms that hold


def _effects(eff: Formula, env: dict[str, str], objs: Relaxed, adds: set[Fact], dels: set[Fact]) -> None:
    head = eff[0] if eff else "and"
    if head == "and":
        for e in eff[1:]:
            _effects(e, env, objs, adds, dels)
    elif head == "not":
        a = eff[1]
        terms: tuple[str, ...] = a[1:]
        dels.add((a[0], *(env.get(t, t) for t in terms)))
    elif head == "forall":
        for e in objs.complete(variables(eff[1]), env):
            _effects(eff[2], e, objs, adds, dels)
    elif head == "when":
        raise NotImplementedError("conditional effects")
    elif head in ("increase", "decrease", "assign", "scale-up", "scale-down"):
        return
    else:
        args: tuple[str, ...] = eff[1:]
        adds.add((eff[0], *(env.get(t, t) for t in args)))


def is_loopless(plan: ActionPlan, domain: Domain, init: list[tuple[str, ...]], objs: Relaxed) -> bool:
    """True when no two states along ``plan`` (from ``init``) are equal; unknown effects count as loopless.
    ``objs`` supplies the typed objects that ``forall`` effects range over. Only fluent atoms are kept in
    the states (static facts, thousands of stream certificates, never change)."""
    # the plans of one request share prefixes: walk them over one tree of states, kept on ``objs``
    root = objs.__dict__.get("_loop_root")
    if root is None or root[0] is not domain:
        fluent = fluent_predicates(domain)
        root = objs.__dict__["_loop_root"] = (domain, _Node(frozenset(f for f in init if f[0] in fluent)))
    node = root[1]
    seen = {node.state}
    for name, args in plan.actions:
        key = (name, args)
        nxt = node.next.get(key)
        if nxt is None:
            act = domain.actions.get(base_action(name))
            if act is None:
                return True
            env = {v: a for (v, _), a in zip(act.params, args, strict=False)}
            adds: set[Fact] = set()
            dels: set[Fact] = set()
            try:
                _effects(act.effect, env, objs, adds, dels)
            except NotImplementedError:
                return True
            nxt = node.next[key] = _Node((node.state - dels) | adds)
        node = nxt
        if node.state in seen:
            return False
        seen.add(node.state)
    return True


class _Node:
    __slots__ = ("next", "state")

    def __init__(self, state: State) -> None:
        self.state = state
        self.next: dict[tuple[str, tuple[str, ...]], _Node] = {}
