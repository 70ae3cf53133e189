"""Generic PDDL semantics: a :class:`DomainModel` for any parsed task, with concrete values.

A domain package that brings no state model of its own gets this one. Its state is the set of fluent facts
(predicates some action changes) with the concrete values of their arguments, as JSON:
``{"facts": [["atpose", "a", 0.1], ["handempty"], ...]}`` (sorted, so equal states have equal digests).
Applying an action applies its effects (adds after deletes, ``forall`` over the problem's objects, ``when``
on the current facts) to the concrete arguments; preconditions are not re-checked here: the skeleton's
tests (scheduled before the step by the skeleton stage) are what certify them in the search.

An action's cost is its ``(increase (total-cost) E)`` on the concrete arguments: numbers, arithmetic, the
package's ``FUNCTIONS`` (``(Dist ?q1 ?q2)`` -> ``dist(q1, q2)``) and the problem's numeric ``:init``
(``(= (PickCost) 1)``). The search adds it to the plan's cost (what ``stop="budget"`` improves).

Streams declared with ``:fluents`` depend on the state (their results are cached per state, and an output
reused in a changed state is verified); every other stream is a function of its inputs.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from services.planner.domain_model import DecisionKind
from services.planner.pddl.model import (
    ARITHMETIC,
    TOTAL_COST,
    arithmetic,
    cost_expressions,
    is_number,
    variables,
)
from services.planner.search.cache import digest

Choices = Callable[[str, Sequence[Any], Any], Sequence[Any]]
Distance = Callable[[str, Sequence[Any], Sequence[Any]], float]


def _key(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=repr)


class GenericModel:
    """``GenericModel(task, values, decisions, choices=..., distance=..., functions=...)`` (task: a
    SymbolicTask; functions: the package's FUNCTIONS by lower-case name)."""

    def __init__(
        self,
        task: Any,
        values: Mapping[str, Any],
        decisions: Mapping[str, DecisionKind],
        *,
        choices: Choices | None = None,
        distance: Distance | None = None,
        functions: Mapping[str, Callable[..., float]] | None = None,
    ) -> None:
        self.task = task
        self.domain = task.domain
        self.values = {str(k).lower(): v for k, v in values.items()}
        self.decisions = dict(decisions)
        self._choices = choices
        self._distance = distance
        self.fluent = _fluent_predicates(self.domain)
        self.fluent_streams = {s.name for s in task.streams if s.fluents}
        self.stream_fluents = {
            s.name: frozenset(f.lower() for f in s.fluents) for s in task.streams if s.fluents
        }
        self.objects: dict[str, str] = dict((*self.domain.constants, *task.problem.objects))
        self.static = {self._fact(a) for a in task.problem.init if a[0] not in self.fluent}
        self.functions = {k.lower(): v for k, v in (functions or {}).items()}
        self.init_numbers = {
            self._fact(tuple(n[1])): float(n[2]) for n in task.problem.numeric if tuple(n[1]) != (TOTAL_COST,)
        }

    # ---- DomainModel ---------------------------------------------------------------------------------
    def value(self, name: str) -> Any:
        return self.values.get(name, name)

    def initial_values(self) -> dict[str, Any]:
        return dict(self.values)

    def initial_state(self) -> dict[str, Any]:
        facts = [self._concrete(a) for a in self.task.problem.init if a[0] in self.fluent]
        return {"facts": sorted(facts, key=_key)}

    def decision_kind(self, stream: str) -> DecisionKind | None:
        return self.decisions.get(stream)

    def discrete_choices(self, stream: str, inputs: Sequence[Any], state: Any) -> Sequence[Any]:
        if self._choices is None:
            raise ValueError(f"{stream} is a discrete decision but nothing enumerates its choices")
        return self._choices(stream, inputs, state)

    def distance(self, stream: str, a: Sequence[Any], b: Sequence[Any]) -> float:
        if self._distance is not None:
            return float(self._distance(stream, a, b))
        return _default_distance(a, b)

    def state_dependent(self, stream: str) -> bool:
        return stream in self.fluent_streams

    def world_key(self, state: Any) -> str:
        return _key(state)

    def stream_key(self, stream: str, state: Any) -> str:
        """What a ``:fluents`` stream's results depend on in ``state``: the facts of its fluents only."""
        wanted = self.stream_fluents.get(stream)
        if wanted is None:
            return digest(state)
        return digest([f for f in state["facts"] if f and f[0] in wanted])

    def apply_action(self, state: Any, action: str, args: Sequence[Any]) -> Any:
        act = self.domain.actions.get(action)
        if act is None:
            raise ValueError(f"unknown action {action!r}")
        if len(args) != len(act.params):
            raise ValueError(f"{action} takes {len(act.params)} arguments, got {len(args)}")
        env = {v: a for (v, _), a in zip(act.params, args, strict=True)}
        facts = {_key(f): f for f in state["facts"]}
        adds: list[list[Any]] = []
        dels: list[list[Any]] = []
        self._effects(act.effect, env, facts, adds, dels)
        for f in dels:
            facts.pop(_key(f), None)
        for f in adds:
            facts[_key(f)] = f
        return {"facts": sorted(facts.values(), key=_key)}

    def action_cost(self, action: str, args: Sequence[Any]) -> float:
        """The action's ``total-cost`` increase on concrete arguments (0 when the domain has no costs)."""
        act = self.domain.actions[action]
        env = {v: a for (v, _), a in zip(act.params, args, strict=True)}
        return sum(self._number(e, env, action) for e in cost_expressions(act.effect))

    def _number(self, expr: Any, env: Mapping[str, Any], action: str) -> float:
        if isinstance(expr, str):
            value = env.get(expr, expr)
            if isinstance(value, int | float) or is_number(value):
                return float(value)
            raise ValueError(f"action {action}: the cost {expr!r} = {value!r} is not a number")
        if expr[0] in ARITHMETIC:
            vals = [self._number(e, env, action) for e in expr[1:]]
            try:
                return arithmetic(expr[0], vals)
            except ZeroDivisionError:
                raise ValueError(f"action {action}: division by zero in its cost") from None
        concrete = [self._term(t, env) for t in expr[1:]]
        fn = self.functions.get(expr[0])
        if fn is not None:
            value = float(fn(*concrete))
            if not math.isfinite(value) or value < 0:
                raise ValueError(
                    f"action {action}: FUNCTIONS[{expr[0]!r}] gave {value}, not a non-negative number"
                )
            return value
        known = self.init_numbers.get(_key([expr[0], *concrete]))
        if known is None:
            raise ValueError(
                f"action {action}: the cost term ({expr[0]} ...) has no value on these arguments "
                f"(not in the problem's :init, no FUNCTIONS[{expr[0]!r}])"
            )
        return known

    # ---- effects ---------------------------------------------------------------------------------------
    def _term(self, term: str, env: Mapping[str, Any]) -> Any:
        return env[term] if term.startswith("?") else self.value(term)

    def _atom(self, atom: Sequence[str], env: Mapping[str, Any]) -> list[Any]:
        return [atom[0], *(self._term(t, env) for t in atom[1:])]

    def _concrete(self, atom: Sequence[str]) -> list[Any]:
        return [atom[0], *(self.value(t) for t in atom[1:])]

    def _fact(self, atom: Sequence[str]) -> str:
        return _key(self._concrete(atom))

    def _effects(
        self,
        eff: Any,
        env: dict[str, Any],
        facts: dict[str, Any],
        adds: list[list[Any]],
        dels: list[list[Any]],
    ) -> None:
        head = eff[0] if eff else "and"
        if head == "and":
            for e in eff[1:]:
                self._effects(e, env, facts, adds, dels)
        elif head == "not":
            if eff[1][0] in self.fluent:
                dels.append(self._atom(eff[1], env))
        elif head == "forall":
            for e in self._bindings(variables(eff[1]), env):
                self._effects(eff[2], e, facts, adds, dels)
        elif head == "when":
            if self._holds(eff[1], env, facts):
                self._effects(eff[2], env, facts, adds, dels)
        elif head in ("increase", "decrease", "assign", "scale-up", "scale-down"):
            return
        elif eff[0] in self.fluent:
            adds.append(self._atom(eff, env))

    def _bindings(self, params: Sequence[tuple[str, str]], env: dict[str, Any]) -> Iterator[dict[str, Any]]:
        if not params:
            yield env
            return
        (var, typ), rest = params[0], params[1:]
        for obj, otype in self.objects.items():
            if typ in ("object", otype) or self._is_a(otype, typ):
                yield from self._bindings(rest, {**env, var: self.value(obj)})

    def _is_a(self, typ: str, ancestor: str) -> bool:
        seen = set()
        while typ and typ not in seen:
            if typ == ancestor:
                return True
            seen.add(typ)
            typ = self.domain.types.get(typ, "")
        return False

    def _holds(self, cond: Any, env: dict[str, Any], facts: dict[str, Any]) -> bool:
        """A ``when`` condition over the current fluent facts and the problem's static facts."""
        head = cond[0] if cond else "and"
        if head == "and":
            return all(self._holds(c, env, facts) for c in cond[1:])
        if head == "or":
            return any(self._holds(c, env, facts) for c in cond[1:])
        if head == "not":
            return not self._holds(cond[1], env, facts)
        if head == "=":
            return _key(self._term(cond[1], env)) == _key(self._term(cond[2], env))
        key = _key(self._atom(cond, env))
        return key in facts if cond[0] in self.fluent else key in self.static


def _fluent_predicates(domain: Any) -> set[str]:
    from services.planner.skeletons.sas import _fluent_predicates as fluent

    return fluent(domain)


def _default_distance(a: Any, b: Any) -> float:
    xa, xb = _numbers(a), _numbers(b)
    if xa and len(xa) == len(xb):
        return math.dist(xa, xb)
    return 0.0 if _key(a) == _key(b) else 1.0


def _numbers(value: Any) -> list[float]:
    if isinstance(value, bool):
        return []
    if isinstance(value, int | float):
        return [float(value)]
    if isinstance(value, list | tuple):
        return [x for v in value for x in _numbers(v)]
    if isinstance(value, dict):
        return [x for k in sorted(value) for x in _numbers(value[k])]
    return []
