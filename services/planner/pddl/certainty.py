"""Which facts of the optimistic problem are certain, and goals that hold for certain.

In the optimistic problem every stream's certified facts hold. For a generator's facts about its own
outputs that is how it will be (a sampled pose is on its region by construction); a *test* about objects
that exist already (``(InRegion A p0 red)`` for the pose A has now) may fail. When the goal holds only
through such facts, planning must not stop there: the plans that achieve it another way are the
alternatives the search needs when the test fails.

``sure(F)`` rewrites a formula so that it holds only when ``F`` holds without relying on an uncertain fact:
an uncertain atom ``(P x)`` becomes ``(and (P x) (etamp-sure-P x))``, where the expansion asserts
``etamp-sure-P`` for the facts of ``P`` that are certain (initial ones, a generator's facts about its
outputs, facts of rules over certain facts). Under negation it turns into its dual ``possible(F)`` (``not P``
holds for sure only when ``P`` cannot possibly hold); derived predicates get sure / possible copies.
"""

from __future__ import annotations

from services.planner.pddl.model import Axiom, Domain, Formula, Predicate, Stream, atoms_of

SURE_PREFIX = "etamp-sure-"
POSSIBLE_PREFIX = "etamp-possible-"


def sure_predicate(name: str) -> str:
    return SURE_PREFIX + name


def fluent_predicates(dom: Domain) -> set[str]:
    """Predicates some action changes (everything else is static in a plan)."""
    out: set[str] = set()

    def walk(e: Formula | str) -> None:
        if not isinstance(e, tuple) or not e:
            return
        if e[0] == "and":
            for x in e[1:]:
                walk(x)
        elif e[0] == "not":
            out.add(e[1][0])
        elif e[0] in ("forall", "when"):
            walk(e[2])
        elif e[0] not in ("increase", "decrease", "assign", "scale-up", "scale-down"):
            out.add(e[0])

    for a in dom.actions.values():
        walk(a.effect)
    return out


def uncertain_predicates(dom: Domain, streams: list[Stream]) -> set[str]:
    """Static predicates a stream may certify about objects that existed before it ran (tests), and those
    rules derive from them."""
    fluent = fluent_predicates(dom)
    out: set[str] = set()
    for s in streams:
        if s.is_rule:
            continue
        for atom in s.certified:
            if not any(arg in s.outputs for arg in atom[1:]):
                out.add(atom[0])
    changed = True
    while changed:
        changed = False
        for s in streams:
            if s.is_rule and any(a[0] in out for a in s.domain):
                for atom in s.certified:
                    if atom[0] not in out:
                        out.add(atom[0])
                        changed = True
    return out - fluent


def dependencies(dom: Domain, formula: Formula) -> set[str]:
    """Every predicate ``formula`` depends on, through the bodies of derived predicates."""
    bodies: dict[str, list[Formula]] = {}
    for ax in dom.axioms:
        bodies.setdefault(ax.name, []).append(ax.body)
    out: set[str] = set()
    todo = [a[0] for a in atoms_of(formula)]
    while todo:
        p = todo.pop()
        if p in out:
            continue
        out.add(p)
        for body in bodies.get(p, ()):
            todo.extend(a[0] for a in atoms_of(body))
    return out


class Certainty:
    """``sure`` / ``possible`` rewrites over a set of uncertain (static) predicates; collects the derived
    predicates it had to copy in :attr:`axioms` and :attr:`predicates`."""

    def __init__(self, dom: Domain, uncertain: set[str]) -> None:
        self.dom = dom
        self.uncertain = uncertain
        self.bodies: dict[str, list[Axiom]] = {}
        for ax in dom.axioms:
            self.bodies.setdefault(ax.name, []).append(ax)
        self.dependent = {d for d in self.bodies if dependencies(dom, (d,)) & uncertain}
        self.axioms: list[Axiom] = []
        self.predicates: dict[str, Predicate] = {}
        for p in sorted(uncertain):
            if p in dom.predicates:
                self.predicates[sure_predicate(p)] = Predicate(sure_predicate(p), dom.predicates[p].params)

    def sure(self, f: Formula) -> Formula:
        return self._rewrite(f, True)

    def _rewrite(self, f: Formula, sure: bool) -> Formula:
        if not isinstance(f, tuple) or not f:
            return f
        head = f[0]
        if head == "not":
            return ("not", self._rewrite(f[1], not sure))
        if head in ("and", "or"):
            return (head, *(self._rewrite(x, sure) for x in f[1:]))
        if head == "imply":
            return ("or", ("not", self._rewrite(f[1], not sure)), self._rewrite(f[2], sure))
        if head in ("exists", "forall"):
            return (head, f[1], self._rewrite(f[2], sure))
        if head == "=":
            return f
        if head in self.dependent:
            name = (SURE_PREFIX if sure else POSSIBLE_PREFIX) + head
            if name not in self.predicates:
                pred = self.dom.predicates[head]
                self.predicates[name] = Predicate(name, pred.params)
                for ax in self.bodies[head]:  # placeholder first: recursive predicates refer to themselves
                    self.axioms.append(Axiom(name, ax.params, ax.body))
                start = len(self.axioms) - len(self.bodies[head])
                for i, ax in enumerate(self.bodies[head]):
                    self.axioms[start + i] = Axiom(name, ax.params, self._rewrite(ax.body, sure))
            return (name, *f[1:])
        if head in self.uncertain and sure:
            return ("and", f, (sure_predicate(head), *f[1:]))
        return f
