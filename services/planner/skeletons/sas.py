"""Ground the optimistic top-k problem ourselves and write Fast Downward's SAS+ file directly.

Why: the planners' Python translator re-parses and re-grounds a problem whose facts we already hold and
whose reachable part we have just computed (the delete-relaxed fixpoint of the level check); it costs
0.1-0.3 s per call here, a large share of the skeleton stage. The task written here is what the
translator writes with ``--keep-unimportant-variables --keep-no-ops``: one binary variable per reachable
fluent atom (nothing pruned, so plans that move bodies the goal does not name survive), derived
variables with axiom layers, the goal as the derived ``etamp-goal-reached``. Static atoms (everything
streams certified) are evaluated during grounding and vanish.

Supported: conjunctions, disjunctions, negation of atoms and equality, ``exists``, ``forall`` effects,
derived predicates without negative cycles, action costs (:class:`~.costs.CostModel`). ``forall`` /
``imply`` conditions arrive compiled into derived predicates
(:func:`~services.planner.pddl.rewrite.compile_universals`).
Anything else (conditional effects) raises :class:`Unsupported` and the caller falls back to the translator.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from services.planner.checkpoint import never
from services.planner.pddl.certainty import fluent_predicates
from services.planner.pddl.ground import Fact, FactIndex, Relaxed, match_conjunction
from services.planner.pddl.model import Domain, Formula, variables
from services.planner.pddl.rewrite import AUX_PREFIX
from services.planner.pddl.writer import GOAL_REACHED, PLAN_END, base_action
from services.planner.skeletons.costs import CostModel

Lit = tuple[bool, tuple[str, ...]]  # (positive, atom) ; equality atoms are ("=", a, b)


class Unsupported(Exception):
    """A construct this grounder does not handle; use the planners' own translator."""


_fresh = itertools.count()


def dnf(f: Formula, types: dict[str, str]) -> list[list[Lit]]:
    """Disjunctive normal form of a condition; ``exists`` variables are renamed apart (types recorded)."""
    head = f[0] if f else "and"
    if head == "and":
        out: list[list[Lit]] = [[]]
        for part in f[1:]:
            out = [a + b for a in out for b in dnf(part, types)]
        return out
    if head == "or":
        return [c for part in f[1:] for c in dnf(part, types)]
    if head == "not":
        g = f[1]
        if g and g[0] == "not":
            return dnf(g[1], types)
        if g and g[0] in ("and", "or", "exists", "forall", "imply"):
            if g[0] == "and":
                return dnf(("or", *(("not", x) for x in g[1:])), types)
            if g[0] == "or":
                return dnf(("and", *(("not", x) for x in g[1:])), types)
            raise Unsupported(f"negated {g[0]}")
        return [[(False, tuple(g))]]
    if head == "exists":
        ren = {}
        for v, t in variables(f[1]):
            new = f"{v}~{next(_fresh)}"
            ren[v] = new
            types[new] = t
        return dnf(_rename(f[2], ren), types)
    if head in ("forall", "imply", "when"):
        raise Unsupported(head)
    return [[(True, tuple(f))]]


def _rename(f: Formula, ren: dict[str, str]) -> Formula:
    return tuple(_rename(x, ren) if isinstance(x, tuple) else ren.get(x, x) for x in f)


@dataclass
class SasTask:
    text: str
    operators: int
    variables: int


class _Grounder:
    def __init__(
        self,
        dom: Domain,
        objects: dict[str, str],
        index: FactIndex,
        init: set[Fact],
        check: Callable[[], None] = never,
    ) -> None:
        self.dom, self.index, self.init = dom, index, init
        self.relaxed = Relaxed(dom, objects, check)  # its bindings call check(): a budget stops the grounding
        self.fluent = _fluent_predicates(dom)
        self.derived = dom.derived
        self.var: dict[Fact, int] = {}
        self.names: list[str] = []
        self.layers: list[int] = []
        layer = _layers(dom)
        for fact in index.order:
            if fact[0] in self.fluent and fact[0] not in self.derived:
                self._new_var(fact, -1)
        for fact in index.order:
            if fact[0] in self.derived:
                self._new_var(fact, layer[fact[0]])

    def _new_var(self, fact: Fact, layer: int) -> None:
        self.var[fact] = len(self.names)
        self.names.append(" ".join(fact))
        self.layers.append(layer)

    def ground(
        self, conj: list[Lit], env: dict[str, str], params: list[tuple[str, str]]
    ) -> Iterator[tuple[dict[str, str], dict[int, int]]]:
        """Bindings and SAS conditions {var: value} of one conjunction; static literals are checked here."""
        pos = tuple(a for p, a in conj if p and a[0] != "=")
        for e in match_conjunction(pos, self.index, env):
            for full in self.relaxed.complete(tuple(params), e):
                conds: dict[int, int] = {}
                ok = True
                for positive, atom in conj:
                    g = (atom[0], *(full.get(t, t) for t in atom[1:]))
                    if atom[0] == "=":
                        if (g[1] == g[2]) != positive:
                            ok = False
                            break
                        continue
                    v = self.var.get(g)
                    if v is None:  # static, or a fluent that is never reachable
                        if positive:
                            if g[0] in self.fluent or g[0] in self.derived or g not in self.init:
                                ok = False
                                break
                        elif g[0] not in self.fluent and g[0] not in self.derived and g in self.init:
                            ok = False
                            break
                        continue
                    want = 0 if positive else 1
                    if conds.get(v, want) != want:
                        ok = False
                        break
                    conds[v] = want
                if ok:
                    yield full, conds

    def effects(self, eff: Formula, env: dict[str, str], adds: set[int], dels: set[int]) -> None:
        head = eff[0] if eff else "and"
        if head == "and":
            for e in eff[1:]:
                self.effects(e, env, adds, dels)
        elif head == "not":
            v = self.var.get((eff[1][0], *(env.get(t, t) for t in eff[1][1:])))
            if v is not None:
                dels.add(v)
        elif head == "forall":
            for e in self.relaxed.complete(variables(eff[1]), env):
                self.effects(eff[2], e, adds, dels)
        elif head in ("increase", "decrease", "assign", "scale-up", "scale-down"):
            return  # costs: CostModel.action_cost
        elif head == "when":
            raise Unsupported("conditional effects")
        else:
            terms: tuple[str, ...] = eff[1:]
            v = self.var.get((eff[0], *(env.get(t, t) for t in terms)))
            if v is None:
                raise Unsupported(f"add effect {eff} outside the relaxed fixpoint")
            adds.add(v)


def _fluent_predicates(dom: Domain) -> set[str]:
    return fluent_predicates(dom)


def _layers(dom: Domain) -> dict[str, int]:
    """Axiom layers: a derived predicate is at least as high as those it uses, higher than negated ones."""
    deps: dict[str, list[tuple[str, bool]]] = {}
    for ax in dom.axioms:
        lits = [lit for conj in dnf(ax.body, {}) for lit in conj]
        deps.setdefault(ax.name, []).extend((a[0], p) for p, a in lits if a[0] in dom.derived)
    layer = dict.fromkeys(deps, 0)
    for _ in range(len(deps) + 1):
        changed = False
        for p, ds in deps.items():
            want = max([layer[q] + (0 if pos else 1) for q, pos in ds] + [0])
            if want > layer[p]:
                layer[p], changed = want, True
        if not changed:
            return layer
    raise Unsupported("derived predicates with a negative cycle")


def write_sas(
    dom: Domain,
    objects: dict[str, str],
    init: list[Fact],
    relaxed_index: FactIndex,
    costs: CostModel | None = None,
    check: Callable[[], None] = never,
) -> SasTask:
    """The SAS+ task of ``dom`` (from :func:`~services.planner.pddl.writer.stop_at_goal`)
    from the full relaxed fixpoint; ``costs`` gives each ground action's cost
    (default: the domain's constants, unit without)."""
    init_set = set(init)
    costs = costs or CostModel(dom, None, None, lambda _name: False)
    g = _Grounder(dom, objects, relaxed_index, init_set, check)
    goal_var = g.var.get((PLAN_END if PLAN_END in dom.predicates else GOAL_REACHED,))
    if goal_var is None:
        raise Unsupported("the goal is not in the relaxed fixpoint")
    ops: list[tuple[str, dict[int, int], list[tuple[int, int, int]], int]] = []
    for act in dom.actions.values():
        types = dict(act.params)
        for conj in dnf(act.precondition, types):
            conj_vars = {t for _, a in conj for t in a[1:] if t.startswith("?")}
            extra = [
                (v, types.get(v, "object"))
                for v in sorted(conj_vars)
                if v not in types or v not in dict(act.params)
            ]
            for env, conds in g.ground(conj, {}, [*act.params, *extra]):
                adds: set[int] = set()
                dels: set[int] = set()
                g.effects(act.effect, env, adds, dels)
                cost = costs.action_cost(act, env)
                args = " ".join(env[v] for v, _ in act.params)
                # an atom both added and deleted ends up true (PDDL)
                effs = [(v, conds.get(v, -1), 0 if v in adds else 1) for v in sorted(adds | dels)]
                prevail = {v: val for v, val in conds.items() if v not in adds and v not in dels}
                ops.append((f"{base_action(act.name)} {args}".rstrip(), prevail, effs, cost))
    rules: list[tuple[dict[int, int], int]] = []
    for ax in dom.axioms:
        types = dict(ax.params)
        # rules only for the head facts the relaxed fixpoint holds (a body that leaves head variables
        # free, like UnsafePose(?o ?p)'s, would otherwise be ground for every tuple of objects): each head
        # fixed first
        heads = [
            dict(zip((v for v, _ in ax.params), args, strict=True))
            for args in relaxed_index.by_pred.get(ax.name, [])
            if len(args) == len(ax.params)
        ]
        for conj in dnf(ax.body, types):
            conj_vars = {t for _, a in conj for t in a[1:] if t.startswith("?")}
            params = [
                *ax.params,
                *((v, types.get(v, "object")) for v in sorted(conj_vars) if v not in dict(ax.params)),
            ]
            for env, conds in (pair for head_env in heads for pair in g.ground(conj, head_env, params)):
                head = (ax.name, *(env[v] for v, _ in ax.params))
                hv = g.var.get(head)
                if hv is None or conds.get(hv) == 0:
                    continue
                rules.append((conds, hv))
    keep = _relevant(g, ops, rules, goal_var)
    new = {old: i for i, old in enumerate(keep)}
    out = ["begin_version", "3", "end_version", "begin_metric", "1", "end_metric", str(len(keep))]
    for i, old in enumerate(keep):
        name = g.names[old]
        out += [
            "begin_variable",
            f"var{i}",
            str(g.layers[old]),
            "2",
            f"Atom {name}",
            f"NegatedAtom {name}",
            "end_variable",
        ]
    out += ["0", "begin_state"]
    facts = list(g.var)
    out += ["0" if (facts[old] in init_set and g.layers[old] < 0) else "1" for old in keep]
    out += ["end_state", "begin_goal", "1", f"{new[goal_var]} 0", "end_goal", str(len(ops))]
    for name, prevail, effs, cost in ops:
        out += [
            "begin_operator",
            name,
            str(len(prevail)),
            *(f"{new[v]} {val}" for v, val in sorted(prevail.items())),
            str(len(effs)),
            *(f"0 {new[v]} {pre} {post}" for v, pre, post in effs),
            str(cost),
            "end_operator",
        ]
    kept_rules = [(body, hv) for body, hv in rules if hv in new]
    out.append(str(len(kept_rules)))
    for body, hv in kept_rules:
        out += [
            "begin_rule",
            str(len(body)),
            *(f"{new[v]} {val}" for v, val in sorted(body.items())),
            f"{new[hv]} 1 0",
            "end_rule",
        ]
    return SasTask("\n".join(out) + "\n", len(ops), len(keep))


def _relevant(
    g: _Grounder,
    ops: list[tuple[str, dict[int, int], list[tuple[int, int, int]], int]],
    rules: list[tuple[dict[int, int], int]],
    goal_var: int,
) -> list[int]:
    """Every variable but the auxiliary derived ones (``forall`` conditions compiled by
    :func:`~services.planner.pddl.rewrite.compile_universals`) that no operator, goal or rule of a kept
    variable needs: those predicates are grounded over all objects of their parameters' types, which would
    hand the planner thousands of variables no operator reads (SymK's BDDs pay for each). Other variables
    stay as they are, so the families' tasks are what they were."""
    needed = {goal_var}
    for _name, prevail, effs, _cost in ops:
        needed.update(prevail)
        needed.update(v for v, pre, _post in effs if pre != -1)
    body_of: dict[int, list[dict[int, int]]] = {}
    for body, hv in rules:
        body_of.setdefault(hv, []).append(body)
    todo = [v for v in needed if g.layers[v] >= 0]
    while todo:
        v = todo.pop()
        for body in body_of.get(v, ()):
            for u in body:
                if u not in needed:
                    needed.add(u)
                    if g.layers[u] >= 0:
                        todo.append(u)
    return [v for v in range(len(g.names)) if v in needed or not g.names[v].startswith(AUX_PREFIX)]
