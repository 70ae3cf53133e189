"""Domain rewrites applied to what the top-k planners see (the retracing keeps the domain as written).

- :func:`forbid_self_moves`: an action that adds ``(AtConf ?q2)`` and deletes ``(AtConf ?q1)`` is a move;
  grounded with ``?q1 = ?q2`` it only toggles side effects (``CanMove``), and such plans took top-k slots
  from real alternatives. The rewrite adds ``(not (= ?q1 ?q2))`` where the domain does not say it already.
- :func:`compile_universals`: ``forall``, ``imply`` and negated ``exists`` conditions become negated
  auxiliary derived predicates (what FD's translator does internally), so our own SAS+ grounder handles
  preconditions such as ``(forall (?o ?p) (imply (AtPose ?o ?p) (CFree ?t ?o ?p)))``.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

from services.planner.pddl.model import Action, Axiom, Domain, Formula, Predicate, TypedList, variables

AUX_PREFIX = "etamp-aux-"


# ---------------------------------------------------------------------------------------------- self moves


def _effect_literals(eff: Formula, positive: bool = True) -> list[tuple[bool, Formula]]:
    if not isinstance(eff, tuple) or not eff:
        return []
    if eff[0] == "and":
        return [lit for e in eff[1:] for lit in _effect_literals(e, positive)]
    if eff[0] == "not":
        return [(False, eff[1])]
    if eff[0] in ("forall", "when", "increase", "decrease", "assign", "scale-up", "scale-down"):
        return []
    return [(True, eff)]


def _conjuncts(f: Formula) -> list[Formula]:
    if isinstance(f, tuple) and f and f[0] == "and":
        return [c for part in f[1:] for c in _conjuncts(part)]
    return [f]


def _ancestors(dom: Domain, t: str) -> set[str]:
    out = {t, "object"}
    while t in dom.types and dom.types[t] and dom.types[t] not in out:
        t = dom.types[t]
        out.add(t)
    return out


def _may_be_equal(dom: Domain, types: dict[str, str], a: str, b: str) -> bool:
    if not dom.typed or not (a.startswith("?") and b.startswith("?")):
        return True
    ta, tb = types.get(a, "object"), types.get(b, "object")
    return ta in _ancestors(dom, tb) or tb in _ancestors(dom, ta)


def self_move_conditions(dom: Domain, act: Action) -> list[Formula]:
    """The inequalities that keep ``act`` from moving something to where it already is."""
    lits = _effect_literals(act.effect)
    adds = [a for p, a in lits if p]
    dels = [a for p, a in lits if not p]
    have = {
        tuple(c[1])
        for c in _conjuncts(act.precondition)
        if isinstance(c, tuple)
        and c
        and c[0] == "not"
        and isinstance(c[1], tuple)
        and c[1]
        and c[1][0] == "="
    }
    types = dict(act.params)
    out: list[Formula] = []
    for add in adds:
        for rem in dels:
            if add[0] != rem[0] or len(add) != len(rem) or add == rem:
                continue
            diff = [(x, y) for x, y in zip(add[1:], rem[1:], strict=True) if x != y]
            if not all(_may_be_equal(dom, types, x, y) for x, y in diff):
                continue
            if any(("=", x, y) in have or ("=", y, x) in have for x, y in diff):
                continue  # the domain already forbids it
            eqs = [("=", y, x) for x, y in diff]
            cond = ("not", eqs[0]) if len(eqs) == 1 else ("not", ("and", *eqs))
            if cond not in out:
                out.append(cond)
    return out


def forbid_self_moves(dom: Domain) -> Domain:
    actions = {}
    changed = False
    for name, act in dom.actions.items():
        conds = self_move_conditions(dom, act)
        if conds:
            changed = True
            act = Action(act.name, act.params, ("and", act.precondition, *conds), act.effect)
        actions[name] = act
    return replace(dom, actions=actions) if changed else dom


# ---------------------------------------------------------------------------------------------- universals


def _needs_compiling(f: Formula, negated: bool = False) -> bool:
    if not isinstance(f, tuple) or not f:
        return False
    head = f[0]
    if head in ("forall", "imply"):
        return True
    if head == "exists":
        return negated or _needs_compiling(f[2], negated)
    if head == "not":
        return _needs_compiling(f[1], not negated)
    if head in ("and", "or"):
        return any(_needs_compiling(x, negated) for x in f[1:])
    return False


def _free(f: Formula | str, bound: frozenset[str], out: list[str]) -> None:
    if isinstance(f, str):
        if f.startswith("?") and f not in bound and f not in out:
            out.append(f)
        return
    if f and f[0] in ("exists", "forall") and len(f) == 3:
        _free(f[2], bound | {v for v, _ in variables(f[1])}, out)
        return
    for x in f[1:]:
        _free(x, bound, out)


class _Compiler:
    def __init__(self, dom: Domain) -> None:
        self.dom = dom
        self.axioms: list[Axiom] = []
        self.preds: dict[str, Predicate] = {}
        self._ids = itertools.count(1)
        self._memo: dict[Formula, Formula] = {}

    def aux(self, exists: Formula, types: dict[str, str]) -> Formula:
        """An auxiliary derived predicate equivalent to the ``exists`` formula; returns its atom."""
        if exists in self._memo:
            return self._memo[exists]
        free: list[str] = []
        _free(exists, frozenset(), free)
        params: TypedList = tuple((v, types.get(v, "object")) for v in free)
        name = f"{AUX_PREFIX}{next(self._ids)}"
        inner = {**types, **dict(variables(exists[1]))}
        body = ("exists", exists[1], self.rewrite(exists[2], inner))
        self.axioms.append(Axiom(name, params, body))
        self.preds[name] = Predicate(name, params)
        atom = (name, *free)
        self._memo[exists] = atom
        return atom

    def rewrite(self, f: Formula, types: dict[str, str]) -> Formula:
        if not isinstance(f, tuple) or not f:
            return f
        head = f[0]
        if head == "imply":
            return self.rewrite(("or", ("not", f[1]), f[2]), types)
        if head == "forall":
            return self.rewrite(("not", ("exists", f[1], ("not", f[2]))), types)
        if head in ("and", "or"):
            return (head, *(self.rewrite(x, types) for x in f[1:]))
        if head == "exists":
            return ("exists", f[1], self.rewrite(f[2], {**types, **dict(variables(f[1]))}))
        if head == "not":
            g = f[1]
            if not isinstance(g, tuple) or not g:
                return f
            if g[0] == "not":
                return self.rewrite(g[1], types)
            if g[0] == "and":
                return self.rewrite(("or", *(("not", x) for x in g[1:])), types)
            if g[0] == "or":
                return self.rewrite(("and", *(("not", x) for x in g[1:])), types)
            if g[0] == "imply":
                return self.rewrite(("and", g[1], ("not", g[2])), types)
            if g[0] == "forall":
                return self.rewrite(("exists", g[1], ("not", g[2])), types)
            if g[0] == "exists":
                return ("not", self.aux(g, types))
            return f
        return f


def compile_universals(dom: Domain) -> Domain:
    """``dom`` with ``forall`` / ``imply`` / negated ``exists`` conditions replaced (unchanged if none)."""
    if not any(_needs_compiling(a.precondition) for a in dom.actions.values()) and not any(
        _needs_compiling(ax.body) for ax in dom.axioms
    ):
        return dom
    c = _Compiler(dom)
    actions = {
        n: Action(a.name, a.params, c.rewrite(a.precondition, dict(a.params)), a.effect)
        for n, a in dom.actions.items()
    }
    axioms = tuple(Axiom(ax.name, ax.params, c.rewrite(ax.body, dict(ax.params))) for ax in dom.axioms)
    return replace(
        dom, actions=actions, axioms=(*axioms, *c.axioms), predicates={**dom.predicates, **c.preds}
    )
