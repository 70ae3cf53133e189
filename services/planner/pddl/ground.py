"""Matching formulas against a set of ground facts, and delete-relaxed reachability.

Used twice by the skeleton stage: to find which stream instances are applicable (a stream's ``:domain``
is a conjunction of atoms), and to tell cheaply, without calling a planner, whether the goal can be
reached at all at a given expansion level (the delete relaxation: negative conditions and deletes are
ignored, so "unreachable" here means unreachable for real).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

from services.planner.checkpoint import never
from services.planner.pddl.model import Domain, Formula, variables

Fact = tuple[str, ...]
Env = dict[str, str]


class Candidates(Protocol):
    """Where atoms are matched: the argument tuples an atom may take under ``env``."""

    def candidates(self, atom: Fact, env: Env) -> list[tuple[str, ...]]: ...


class FactIndex:
    """Ground facts by predicate, with a per-argument-position index for joins."""

    def __init__(self, facts: Iterable[Fact] = ()) -> None:
        self.facts: set[Fact] = set()
        self.order: list[Fact] = []  # insertion order: written PDDL must not depend on hash seeds
        self.by_pred: dict[str, list[tuple[str, ...]]] = defaultdict(list)
        self.by_arg: dict[tuple[str, int, str], list[tuple[str, ...]]] = defaultdict(list)
        for f in facts:
            self.add(f)

    def add(self, fact: Fact) -> bool:
        if fact in self.facts:
            return False
        self.facts.add(fact)
        self.order.append(fact)
        args = fact[1:]
        self.by_pred[fact[0]].append(args)
        for i, a in enumerate(args):
            self.by_arg[(fact[0], i, a)].append(args)
        return True

    def __contains__(self, fact: Fact) -> bool:
        return fact in self.facts

    def contains(self, fact: Fact) -> bool:
        return fact in self.facts

    def candidates(self, atom: Fact, env: Env) -> list[tuple[str, ...]]:
        best: list[tuple[str, ...]] | None = None
        for i, a in enumerate(atom[1:]):
            v = env.get(a, a) if a.startswith("?") else a
            if not v.startswith("?"):
                lst = self.by_arg.get((atom[0], i, v), [])
                if best is None or len(lst) < len(best):
                    best = lst
        return self.by_pred.get(atom[0], []) if best is None else best


def _bound(term: str, env: Env) -> str | None:
    if term.startswith("?"):
        return env.get(term)
    return term


def match_atom(atom: Fact, index: Candidates, env: Env) -> Iterator[Env]:
    terms = atom[1:]
    contains = getattr(index, "contains", None)
    if contains is not None:  # a fully bound atom is one set lookup, not a scan of its candidates
        ground = tuple(_bound(t, env) for t in terms)
        if None not in ground:
            if contains((atom[0], *ground)):
                yield env
            return
    for args in index.candidates(atom, env):
        if len(args) != len(terms):
            continue
        new: Env | None = None
        ok = True
        for t, a in zip(terms, args, strict=True):
            b = _bound(t, env) if new is None else _bound(t, new)
            if b is None:
                if new is None:
                    new = dict(env)
                new[t] = a
            elif b != a:
                ok = False
                break
        if ok:
            yield env if new is None else new


def match_conjunction(atoms: tuple[Fact, ...], index: Candidates, env: Env | None = None) -> Iterator[Env]:
    """All bindings that make every atom true in ``index`` (most-bound atom first)."""
    env = env or {}
    if not atoms:
        yield env
        return
    best_i = max(range(len(atoms)), key=lambda i: sum(1 for t in atoms[i][1:] if _bound(t, env) is not None))
    rest = atoms[:best_i] + atoms[best_i + 1 :]
    for e in match_atom(atoms[best_i], index, env):
        yield from match_conjunction(rest, index, e)


class Relaxed:
    """Delete-relaxed evaluation of a domain's formulas over typed objects."""

    def __init__(self, dom: Domain, objects: dict[str, str], check: Callable[[], None] = never) -> None:
        self.check = check  # called per binding: a services.planner.checkpoint.Checkpoint stops a long run
        self._sites: dict[str, list[tuple[tuple[str, ...], dict[str, list[tuple[str, int]]]]]] | None = None
        self.dom = dom
        self.by_type: dict[str, list[str]] = defaultdict(list)
        for o, t in objects.items():
            for anc in self._ancestors(t):
                self.by_type[anc].append(o)
        self.all_objects = list(objects)

    def _ancestors(self, t: str) -> list[str]:
        out = [t]
        seen = {t}
        while t in self.dom.types and self.dom.types[t] and self.dom.types[t] not in seen:
            t = self.dom.types[t]
            seen.add(t)
            out.append(t)
        if "object" not in seen:
            out.append("object")
        return out

    def objects_of(self, typ: str) -> list[str]:
        return self.all_objects if typ == "object" or not self.dom.typed else self.by_type.get(typ, [])

    def satisfy(self, f: Formula, env: Env, index: FactIndex) -> Iterator[Env]:
        head = f[0] if f else "and"
        if head == "and":
            parts = list(f[1:])
            # plain atoms first: they bind variables cheaply
            parts.sort(
                key=lambda p: (
                    0 if p and p[0] not in ("and", "or", "not", "exists", "forall", "imply", "=") else 1
                )
            )
            yield from self._conj(parts, env, index)
        elif head == "or":
            for p in f[1:]:
                yield from self.satisfy(p, env, index)
        elif head in ("not", "forall", "imply"):
            yield env  # relaxed: negative and universal conditions are assumed satisfiable
        elif head == "=":
            a, b = _bound(f[1], env), _bound(f[2], env)
            if a is None or b is None or a == b:
                yield env
        elif head == "exists":
            local = [v for v, _ in variables(f[1])]
            for e in self.satisfy(f[2], env, index):
                yield {k: v for k, v in e.items() if k not in local or k in env}
        else:
            for e in match_atom(f, index, env):
                self.check()
                yield e

    def _conj(self, parts: list[Formula], env: Env, index: FactIndex) -> Iterator[Env]:
        if not parts:
            yield env
            return
        for e in self.satisfy(parts[0], env, index):
            yield from self._conj(parts[1:], e, index)

    def complete(
        self, params: tuple[tuple[str, str], ...], env: Env, ranges: dict[str, set[str]] | None = None
    ) -> Iterator[Env]:
        """Bind the parameters a precondition left free to every object of their type (or of ``ranges``)."""
        free = [(v, t) for v, t in params if v not in env]
        if not free:
            self.check()
            yield env
            return
        v, t = free[0]
        values = ranges.get(v) if ranges else None
        for o in self.objects_of(t) if values is None else values:
            yield from self.complete(params, {**env, v: o}, ranges)

    def _head_ranges(
        self, name: str, params: tuple[tuple[str, str], ...], index: FactIndex, goal: Formula | None = None
    ) -> dict[str, set[str]]:
        """For a derived predicate's head variables, the objects any use of it can ask about.

        A head variable its body leaves free (PDDLStream's ``UnsafePose(?o ?p)`` is ``exists (?o2 ?p2) ...
        (not (CFree ?o ?p ?o2 ?p2))``) would range over every object, and in an untyped domain that is every
        pair of objects. Each use, ``(not (UnsafePose ?o ?p))`` in ``place``, binds its arguments by the
        plain atoms beside it (``Kin ?o ?p ...``): only objects in those positions of facts can be asked."""
        if self._sites is None:
            self._sites = _demand_sites(self.dom, goal)
        out: dict[str, set[str]] = {}
        for pos, (var, _) in enumerate(params):
            values: set[str] = set()
            unbound = False  # a use leaves it a free parameter of the user: any object
            for terms, binders in self._sites.get(name, ()):
                term = terms[pos] if pos < len(terms) else None
                if term is None:
                    continue
                if not term.startswith("?"):
                    values.add(term)
                    continue
                if term not in binders:
                    unbound = True
                    break
                candidates: set[str] | None = None
                for pred, j in binders[term]:
                    found = {args[j] for args in index.by_pred.get(pred, []) if j < len(args)}
                    candidates = found if candidates is None else candidates & found
                values |= candidates or set()
            if not unbound and self._sites.get(name):
                out[var] = values
        return out

    def adds(self, eff: Formula, env: Env, index: FactIndex) -> Iterator[Fact]:
        head = eff[0] if eff else "and"
        if head == "and":
            for e in eff[1:]:
                yield from self.adds(e, env, index)
        elif head in ("not", "increase", "decrease", "assign", "scale-up", "scale-down"):
            return
        elif head == "when":
            for e in self.satisfy(eff[1], env, index):
                yield from self.adds(eff[2], e, index)
        elif head == "forall":
            for e in self.complete(variables(eff[1]), env):
                yield from self.adds(eff[2], e, index)
        else:
            terms: tuple[str, ...] = eff[1:]
            yield (eff[0], *(env.get(t, t) for t in terms))

    def reachable(self, init: Iterable[Fact], goal: Formula) -> bool:
        """Is ``goal`` true in the delete-relaxed fixpoint of ``init``
        under the domain's actions and axioms?"""
        return self._run(init, goal)[0]

    def holds(self, goal: Formula, index: FactIndex) -> bool:
        """Is ``goal`` true over the facts of ``index`` (e.g. a :meth:`closure`), relaxed as above?"""
        return next(self.satisfy(goal, {}, index), None) is not None

    def closure(self, init: Iterable[Fact]) -> FactIndex:
        """Every fact true in the delete-relaxed fixpoint (actions and axioms), for grounding."""
        return self._run(init, None)[1]

    def _run(self, init: Iterable[Fact], goal: Formula | None) -> tuple[bool, FactIndex]:
        index = FactIndex(init)
        ops = [(a.params, a.precondition, a.effect) for a in self.dom.actions.values()]
        n_actions = len(ops)
        ops += [(ax.params, ax.body, (ax.name, *(v for v, _ in ax.params))) for ax in self.dom.axioms]
        fired: set[tuple[Any, ...]] = set()
        changed = True
        while changed:
            if goal is not None and next(self.satisfy(goal, {}, index), None) is not None:
                return True, index
            changed = False
            for i, (params, pre, eff) in enumerate(ops):
                new: list[Fact] = []
                ranges = self._head_ranges(eff[0], params, index, goal) if i >= n_actions else None
                for env in list(self.satisfy(pre, {}, index)):
                    for full in self.complete(params, env, ranges):
                        key = (i, *(full[v] for v, _ in params))
                        if key in fired:
                            continue
                        fired.add(key)
                        new.extend(self.adds(eff, full, index))
                # added at once, so the operators after this one already see them: the fixpoint is the
                # same, reached in a few rounds instead of one round per relaxed plan step (cook 8: 20)
                for fact in new:
                    changed |= index.add(fact)
        return goal is not None and next(self.satisfy(goal, {}, index), None) is not None, index


def _demand_sites(
    dom: Domain, goal: Formula | None = None
) -> dict[str, list[tuple[tuple[str, ...], dict[str, list[tuple[str, int]]]]]]:
    """Derived predicate -> its uses: (argument terms, variable -> the (predicate, position) of plain atoms of
    the same conjunction that bind it).
    A use under a quantifier binds nothing here (its variables are free)."""
    derived = dom.derived
    sites: dict[str, list[tuple[tuple[str, ...], dict[str, list[tuple[str, int]]]]]] = {}

    def conjuncts(f: Formula | str) -> list[Formula | str]:
        if isinstance(f, tuple) and f and f[0] == "and":
            return [x for part in f[1:] for x in conjuncts(part)]
        return [f]

    def visit(formula: Formula) -> None:
        parts = conjuncts(formula)
        binders: dict[str, list[tuple[str, int]]] = {}
        for a in parts:
            if (
                isinstance(a, tuple)
                and a
                and a[0] not in ("not", "or", "exists", "forall", "imply", "=", "when")
                and a[0] not in derived
            ):
                for j, t in enumerate(a[1:]):
                    if isinstance(t, str) and t.startswith("?"):
                        binders.setdefault(t, []).append((a[0], j))
        for a in parts:
            uses = _derived_atoms(a, derived)
            for atom, quantified in uses:
                sites.setdefault(atom[0], []).append((tuple(atom[1:]), {} if quantified else binders))

    for act in dom.actions.values():
        visit(act.precondition)
    for ax in dom.axioms:
        visit(ax.body)
    if goal is not None:
        visit(goal)
    return sites


def _derived_atoms(
    f: Formula | str, derived: set[str], quantified: bool = False
) -> list[tuple[Formula, bool]]:
    if not isinstance(f, tuple) or not f:
        return []
    head = f[0]
    if head in ("not", "and", "or", "imply"):
        return [x for part in f[1:] for x in _derived_atoms(part, derived, quantified)]
    if head in ("exists", "forall"):
        return _derived_atoms(f[2], derived, True)
    if head == "when":
        return _derived_atoms(f[1], derived, quantified)
    return [(f, quantified)] if head in derived else []
