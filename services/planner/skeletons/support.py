"""What a step relies on: the stream-certified facts behind a precondition or the goal, in one state.

PDDLStream schedules, before each action, every stream result that action's preconditions need, following
the axioms behind them. ``(not (UnsafeTraj ?t))`` with ``UnsafeTraj`` derived from
``(exists (?o ?p) (and (AtPose ?o ?p) (not (CFree ?t ?o ?p))))`` holds because, for every ``(?o ?p)`` with
``(AtPose ?o ?p)`` true *in that state*, the test certified ``(CFree ?t ?o ?p)``: those tests are what the
step relies on. :meth:`Support.of` computes that set for any formula, exactly (closed world over the
state's fluents and the expansion's static facts):

- an atom that must hold relies on itself if a stream certified it; one that must not hold, on nothing;
- ``and`` that must hold relies on all parts, one that must not on its cheapest false part (``or`` dually);
- ``exists`` that must hold relies on its cheapest witness; one that must not, on every binding (only the
  bindings that make the body's plain positive atoms true matter: any other is false for free);
- a derived atom is the ``exists`` of its axioms' bodies; ``not`` swaps "must hold" and "must not";
  ``imply`` and ``forall`` are rewritten into these.

"Cheapest" is the fewest certified facts, ties to the first in the facts' order, so retracing is
deterministic.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping

from services.planner.pddl.certainty import fluent_predicates
from services.planner.pddl.ground import Fact, FactIndex, Relaxed, match_conjunction
from services.planner.pddl.model import Action, Domain, Formula, variables

Env = dict[str, str]
Facts = dict[Fact, None]  # an ordered set
_EXISTS = "exists*"  # internal node: (_EXISTS, ((var, type), ...), body)


def normalize(f: Formula, negate: bool = False) -> Formula:
    """``imply`` and ``forall`` rewritten, negation pushed down to atoms and quantifiers (negation normal
    form); quantifiers as ``(exists*, typed vars, body)``. Pushing the negation in matters for speed:
    ``forall (?b ?p) (imply (and (Pose ?b ?p) (AtPose ?b ?p)) (CFree ...))`` becomes ``not exists (?b ?p)
    (and (Pose ?b ?p) (AtPose ?b ?p) (not (CFree ...)))``, whose bindings are the matches of its plain
    atoms instead of every pair of objects."""
    if not isinstance(f, tuple) or not f:
        return ("or",) if negate else f  # the empty conjunction is true; negated, an empty disjunction
    head = f[0]
    if head == "imply":
        return normalize(("or", ("not", f[1]), f[2]), negate)
    if head == "not":
        return normalize(f[1], not negate)
    if head == "forall":  # forall x. B  =  not exists x. not B
        inner = (_EXISTS, variables(f[1]), normalize(f[2], True))
        return inner if negate else ("not", inner)
    if head == "exists":
        inner = (_EXISTS, variables(f[1]), normalize(f[2]))
        return ("not", inner) if negate else inner
    if head in ("and", "or"):
        flipped = {"and": "or", "or": "and"}[head] if negate else head
        return (flipped, *(normalize(x, negate) for x in f[1:]))
    return ("not", f) if negate else f


def _plain_atoms(body: Formula, derived: set[str]) -> tuple[Fact, ...]:
    """Positive non-derived atoms of the body's top-level conjunction (they must hold for it to hold)."""
    if not isinstance(body, tuple) or not body:
        return ()
    if body[0] == "and":
        return tuple(a for part in body[1:] for a in _plain_atoms(part, derived))
    if body[0] in ("not", "or", _EXISTS, "=") or body[0] in derived:
        return ()
    return (body,)


def _free_vars(f: Formula | str, bound: frozenset[str], out: list[str]) -> None:
    if isinstance(f, str):
        if f.startswith("?") and f not in bound and f not in out:
            out.append(f)
    elif f and f[0] == _EXISTS:
        _free_vars(f[2], bound | {v for v, _ in f[1]}, out)
    elif f:
        for x in f[1:]:
            _free_vars(x, bound, out)


class _StateIndex:
    """Matching over a state: fluent atoms from the state, everything else from the static facts."""

    def __init__(self, static: FactIndex, state: State, fluent_preds: set[str]) -> None:
        self.static, self.state, self.fluent_preds = static, state, fluent_preds

    def candidates(self, atom: Fact, env: Env) -> list[tuple[str, ...]]:
        if atom[0] in self.fluent_preds:
            return self.state.by_pred().get(atom[0], [])
        return self.static.candidates(atom, env)

    def contains(self, fact: Fact) -> bool:
        if fact[0] in self.fluent_preds:
            return fact in self.state.fluents
        return fact in self.static


class State:
    """One state along a plan (its fluent atoms), with memoised derived atoms and successors: plans share
    prefixes, so a level's plans are walked over one tree of states."""

    def __init__(self, fluents: frozenset[Fact]) -> None:
        self.fluents = fluents
        self._by_pred: dict[str, list[tuple[str, ...]]] | None = None
        self.memo: dict[tuple[Fact, bool], Facts | None] = {}
        self.next: dict[tuple[str, tuple[str, ...]], State] = {}
        self.relied: dict[tuple[str, tuple[str, ...]], Facts | None] = {}

    def by_pred(self) -> dict[str, list[tuple[str, ...]]]:
        if self._by_pred is None:
            out: dict[str, list[tuple[str, ...]]] = {}
            for f in sorted(self.fluents):  # sorted: the order of witnesses must not depend on hash seeds
                out.setdefault(f[0], []).append(f[1:])
            self._by_pred = out
        return self._by_pred


class Support:
    """Support computation for one domain over one expansion's facts."""

    def __init__(
        self, domain: Domain, static: FactIndex, certified: Mapping[Fact, object], objects: dict[str, str]
    ) -> None:
        self.domain = domain
        self.static = static
        self.certified = certified
        self.fluent = fluent_predicates(domain)
        self.derived = domain.derived
        self.relaxed = Relaxed(domain, objects)
        self.axioms: dict[str, list[tuple[tuple[str, ...], Formula]]] = {}
        for ax in domain.axioms:
            body = normalize(ax.body)
            head_vars = tuple(v for v, _ in ax.params)
            extra: list[str] = []
            _free_vars(body, frozenset(head_vars), extra)
            if extra:
                body = (_EXISTS, tuple((v, "object") for v in extra), body)
            self.axioms.setdefault(ax.name, []).append((head_vars, body))
        self._normal: dict[int, tuple[Formula, Formula]] = {}
        self._active: set[tuple[Fact, bool]] = set()
        self._initial: State | None = None

    # ------------------------------------------------------------------ states

    def initial(self, init: Iterable[Fact]) -> State:
        if self._initial is None:
            self._initial = State(frozenset(f for f in init if f[0] in self.fluent))
        return self._initial

    def successor(self, state: State, act: Action, args: tuple[str, ...], env: Env) -> State:
        key = (act.name, args)
        nxt = state.next.get(key)
        if nxt is None:
            adds: set[Fact] = set()
            dels: set[Fact] = set()
            self._effects(state, act.effect, env, adds, dels)
            nxt = state.next[key] = State((state.fluents - dels) | adds)
        return nxt

    def precondition(self, state: State, act: Action, args: tuple[str, ...], env: Env) -> Facts | None:
        """What ``act`` with ``args`` relies on in ``state`` (memoised per state)."""
        key = (act.name, args)
        if key not in state.relied:
            state.relied[key] = self.of(state, act.precondition, env)
        return state.relied[key]

    def _effects(self, state: State, eff: Formula, env: Env, adds: set[Fact], dels: set[Fact]) -> None:
        head = eff[0] if eff else "and"
        if head == "and":
            for e in eff[1:]:
                self._effects(state, e, env, adds, dels)
        elif head == "not":
            a = eff[1]
            dels.add((a[0], *(env.get(t, t) for t in a[1:])))
        elif head == "forall":
            for e in self.relaxed.complete(variables(eff[1]), env):
                self._effects(state, eff[2], e, adds, dels)
        elif head == "when":
            if self.of(state, eff[1], env) is not None:
                self._effects(state, eff[2], env, adds, dels)
        elif head in ("increase", "decrease", "assign", "scale-up", "scale-down"):
            return
        else:
            terms: tuple[str, ...] = eff[1:]
            adds.add((eff[0], *(env.get(t, t) for t in terms)))

    # ------------------------------------------------------------------ support

    def of(self, state: State, formula: Formula, env: Env, want: bool = True) -> Facts | None:
        """The certified facts that make ``formula`` evaluate to ``want`` in ``state`` (None: it does not)."""
        key = id(formula)
        cached = self._normal.get(key)
        if cached is None or cached[0] is not formula:
            cached = (formula, normalize(formula))
            self._normal[key] = cached
        return self._sup(state, cached[1], want, env)

    def _sup(self, state: State, f: Formula, want: bool, env: Env) -> Facts | None:
        head = f[0] if f else "and"
        if head in ("and", "or"):
            if (head == "and") == want:  # every part must come out as `want`
                out: Facts = {}
                for p in f[1:]:
                    s = self._sup(state, p, want, env)
                    if s is None:
                        return None
                    out.update(s)
                return out
            return self._cheapest(self._sup(state, p, want, env) for p in f[1:])
        if head == "not":
            return self._sup(state, f[1], not want, env)
        if head == _EXISTS:
            body = f[2]
            bindings = self._bindings(state, f[1], body, env)
            if want:
                return self._cheapest(self._sup(state, body, True, b) for b in bindings)
            out = {}
            for b in bindings:
                s = self._sup(state, body, False, b)
                if s is None:
                    return None
                out.update(s)
            return out
        if head == "=":
            return {} if (env.get(f[1], f[1]) == env.get(f[2], f[2])) == want else None
        terms: tuple[str, ...] = f[1:]
        return self._atom(state, (head, *(env.get(t, t) for t in terms)), want)

    @staticmethod
    def _cheapest(options: Iterator[Facts | None]) -> Facts | None:
        best: Facts | None = None
        for s in options:
            if s is not None and (best is None or len(s) < len(best)):
                best = s
                if not s:
                    break
        return best

    def _atom(self, state: State, fact: Fact, want: bool) -> Facts | None:
        pred = fact[0]
        if pred in self.derived:
            return self._derived(state, fact, want)
        holds = fact in state.fluents if pred in self.fluent else fact in self.static
        if holds != want:
            return None
        if want and pred not in self.fluent and fact in self.certified:
            return {fact: None}
        return {}

    def _derived(self, state: State, fact: Fact, want: bool) -> Facts | None:
        key = (fact, want)
        if key in state.memo:
            return state.memo[key]
        if key in self._active:  # a recursive derived predicate: this branch proves nothing
            return None
        self._active.add(key)
        try:
            results = []
            for head_vars, body in self.axioms.get(fact[0], ()):
                env = dict(zip(head_vars, fact[1:], strict=False))
                results.append(self._sup(state, body, want, env))
            if want:
                out = self._cheapest(iter(results))
            else:
                out = {}
                for s in results:
                    if s is None:
                        out = None
                        break
                    out.update(s)
        finally:
            self._active.discard(key)
        state.memo[key] = out
        return out

    def _bindings(
        self, state: State, typed: tuple[tuple[str, str], ...], body: Formula, env: Env
    ) -> list[Env]:
        """Bindings of ``typed`` under which ``body`` can hold: matches of its plain positive atoms, then
        every object of their type for variables those atoms leave open."""
        names = {v for v, _ in typed}
        inner = {k: x for k, x in env.items() if k not in names}  # quantified variables shadow outer ones
        atoms = tuple(a for a in _plain_atoms(body, self.derived) if any(t in names for t in a[1:]))
        index = _StateIndex(self.static, state, self.fluent)
        out: list[Env] = []
        for e in match_conjunction(atoms, index, inner):
            out.extend(self.relaxed.complete(typed, e))
        return out
