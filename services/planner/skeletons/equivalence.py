"""Plans that are one skeleton: equal up to the order of independent steps and the renaming of
interchangeable optimistic objects, recognised from the action plan alone, before it is retraced.

Top-k planners return every order of steps that do not interact (``clean a`` anywhere between placing
``a`` in the sink and picking it up again; ``cook b`` before or after the arm's next move): hundreds of
plans with the same bindings to find, each retraced and each admitted at the search's root as if it were
new. Two actions are independent when neither writes a fact the other reads or writes. What an action
reads is its precondition's fluent atoms, followed through the axioms of derived predicates (a variable
the formula does not bind reads every value, ``*``), plus the ``:fluents`` of the streams that certify its
static facts (a motion planned around the blocks reads where every block stands); what it writes is its
effects. A plan's key is the lexicographically smallest order of its actions that keeps every dependent
pair in place (the normal form of its trace), with each optimistic object named by its provenance (the
stream and inputs that produce it, recursively) and, among objects of the same provenance, by order of
first use.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from services.planner.pddl.certainty import fluent_predicates
from services.planner.pddl.model import Action, Domain, Formula, Stream, variables
from services.planner.pddl.writer import base_action
from services.planner.skeletons.expansion import Expansion
from services.planner.skeletons.topk import ActionPlan

ANY = "*"  # an argument: any value
EVERY = "**"  # the arguments of ``(pred, EVERY)``: every fact of pred; the predicate EVERY: every fact
Pattern = tuple[str, ...]  # a fact whose arguments may be ANY
Ground = tuple[str, tuple[str, ...]]  # (action, arguments)


def _matches(a: Pattern, b: Pattern) -> bool:
    if a[0] == EVERY or b[0] == EVERY:
        return True
    if a[0] != b[0]:
        return False
    if a[1:] == (EVERY,) or b[1:] == (EVERY,):
        return True
    return len(a) == len(b) and all(x in (y, ANY) or y == ANY for x, y in zip(a[1:], b[1:], strict=True))


class Footprints:
    """What ground actions read and write, and which pairs are independent (memoised: plans of one request
    share most of their actions)."""

    def __init__(self, domain: Domain, streams: Iterable[Stream] = ()) -> None:
        self.domain = domain
        self.fluent = fluent_predicates(domain)
        self.derived = domain.derived
        self.axioms: dict[str, list[tuple[tuple[str, ...], Formula]]] = {}
        for ax in domain.axioms:
            self.axioms.setdefault(ax.name, []).append((tuple(v for v, _ in ax.params), ax.body))
        # a static fact certified by a stream with :fluents depends on the facts of those predicates
        self.through: dict[str, set[str]] = {}
        for s in streams:
            if s.fluents:
                for atom in s.certified:
                    self.through.setdefault(atom[0], set()).update(f.lower() for f in s.fluents)
        self._reads: dict[Ground, tuple[Pattern, ...]] = {}
        self._writes: dict[Ground, tuple[Pattern, ...]] = {}
        self._independent: dict[tuple[Ground, Ground], bool] = {}

    def independent(self, a: Ground, b: Ground) -> bool:
        key = (a, b) if a <= b else (b, a)
        out = self._independent.get(key)
        if out is None:
            out = self._independent[key] = not (
                self._touches(self.writes(a), (*self.reads(b), *self.writes(b)))
                or self._touches(self.writes(b), self.reads(a))
            )
        return out

    @staticmethod
    def _touches(writes: tuple[Pattern, ...], others: tuple[Pattern, ...]) -> bool:
        return any(_matches(w, o) for w in writes for o in others)

    def reads(self, g: Ground) -> tuple[Pattern, ...]:
        if g not in self._reads:
            self._footprint(g)
        return self._reads[g]

    def writes(self, g: Ground) -> tuple[Pattern, ...]:
        if g not in self._writes:
            self._footprint(g)
        return self._writes[g]

    def _footprint(self, g: Ground) -> None:
        act = self.domain.actions.get(base_action(g[0]))
        reads: set[Pattern] = set()
        writes: set[Pattern] = set()
        if act is None:  # unknown: depends on everything
            reads.add((EVERY,))
            writes.add((EVERY,))
        else:
            env = {v: a for (v, _), a in zip(act.params, g[1], strict=False)}
            self._read(act.precondition, env, reads, set())
            self._effects(act, act.effect, env, reads, writes)
        self._reads[g], self._writes[g] = tuple(sorted(reads)), tuple(sorted(writes))

    def _read(self, f: Formula, env: dict[str, str], out: set[Pattern], active: set[Pattern]) -> None:
        if not isinstance(f, tuple) or not f:
            return
        head = f[0]
        if head in ("and", "or", "not", "imply"):
            for part in f[1:]:
                self._read(part, env, out, active)
        elif head in ("exists", "forall"):
            bound = {v for v, _ in variables(f[1])}
            self._read(f[2], {k: x for k, x in env.items() if k not in bound}, out, active)
        elif head != "=":
            terms: tuple[str, ...] = f[1:]
            atom = (head, *(env.get(t, ANY) if t.startswith("?") else t for t in terms))
            self._atom(atom, out, active)

    def _atom(self, atom: Pattern, out: set[Pattern], active: set[Pattern]) -> None:
        pred = atom[0]
        if pred in self.derived:
            if atom in active:
                return
            active.add(atom)
            for head_vars, body in self.axioms.get(pred, ()):
                env = {v: a for v, a in zip(head_vars, atom[1:], strict=False) if a != ANY}
                self._read(body, env, out, active)
        elif pred in self.fluent:
            out.add(atom)
        for fluent in self.through.get(pred, ()):
            out.add((fluent, EVERY))

    def _effects(
        self, act: Action, eff: Formula, env: dict[str, str], reads: set[Pattern], writes: set[Pattern]
    ) -> None:
        if not isinstance(eff, tuple) or not eff:
            return
        head = eff[0]
        if head == "and":
            for e in eff[1:]:
                self._effects(act, e, env, reads, writes)
        elif head == "not":
            self._effects(act, eff[1], env, reads, writes)
        elif head == "forall":
            bound = {v for v, _ in variables(eff[1])}
            self._effects(act, eff[2], {k: x for k, x in env.items() if k not in bound}, reads, writes)
        elif head == "when":
            self._read(eff[1], env, reads, set())
            self._effects(act, eff[2], env, reads, writes)
        elif head not in ("increase", "decrease", "assign", "scale-up", "scale-down"):
            terms: tuple[str, ...] = eff[1:]
            writes.add((head, *(env.get(t, ANY) if t.startswith("?") else t for t in terms)))


class PlanKeys:
    """The key of a plan under :func:`Footprints.independent` reordering and provenance renaming."""

    def __init__(self, domain: Domain, streams: Iterable[Stream] = ()) -> None:
        self.footprints = Footprints(domain, streams)

    def key(self, plan: ActionPlan, exp: Expansion) -> tuple[tuple[Any, ...], ActionPlan]:
        """The plan's key, and the plan in the normal form's order (what every plan of its class retraces
        to, whichever came first)."""
        actions: list[Ground] = [(base_action(n), tuple(a)) for n, a in plan.actions]
        # provenance terms and their sort strings, memoised on the expansion (objects only get added)
        memo: tuple[dict[str, Any], dict[Ground, tuple[Any, str]]] = exp.__dict__.setdefault(
            "_plan_key_terms", ({}, {})
        )
        terms, labelled = memo
        labels = []
        for g in actions:
            label = labelled.get(g)
            if label is None:
                t = (g[0], tuple(self._term(x, exp, terms) for x in g[1]))
                label = labelled[g] = (t, repr(t))
            labels.append(label)
        order = self._normal_form(actions, [text for _, text in labels])
        ranks: dict[str, int] = {}  # optimistic object -> its rank among objects of the same provenance
        seen: dict[Any, int] = {}
        out = []
        for i in order:
            name, args = actions[i]
            renamed: list[Any] = []
            for x, t in zip(args, labels[i][0][1], strict=True):
                if x in exp.producer:
                    if x not in ranks:
                        ranks[x] = seen[t] = seen.get(t, 0) + 1
                    renamed.append((t, ranks[x]))
                else:
                    renamed.append(x)
            out.append((name, tuple(renamed)))
        canonical = ActionPlan(tuple(plan.actions[i] for i in order), plan.cost)
        return tuple(out), canonical

    def _term(self, x: str, exp: Expansion, memo: dict[str, Any]) -> Any:
        """An optimistic object as the stream instance behind it (recursively); an original as itself."""
        inst = exp.producer.get(x)
        if inst is None:
            return x
        if x not in memo:
            memo[x] = (
                "#",
                inst.stream,
                tuple(self._term(i, exp, memo) for i in inst.inputs),
                inst.outputs.index(x),
            )
        return memo[x]

    def _normal_form(self, actions: list[Ground], labels: list[str]) -> list[int]:
        """Indices of the plan's actions in the smallest order (by label, ties by position) that keeps every
        pair of dependent actions in their plan order."""
        n = len(actions)
        before: list[list[int]] = [[] for _ in range(n)]  # earlier dependent actions
        for j in range(n):
            for i in range(j):
                if not self.footprints.independent(actions[i], actions[j]):
                    before[j].append(i)
        waiting = [len(b) for b in before]
        after: list[list[int]] = [[] for _ in range(n)]
        for j, bs in enumerate(before):
            for i in bs:
                after[i].append(j)
        ready = [j for j in range(n) if not waiting[j]]
        order: list[int] = []
        while ready:
            best = min(ready, key=lambda j: (labels[j], j))
            ready.remove(best)
            order.append(best)
            for j in after[best]:
                waiting[j] -= 1
                if not waiting[j]:
                    ready.append(j)
        return order
