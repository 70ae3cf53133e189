"""Action costs of the optimistic problem: ``(increase (total-cost) E)`` evaluated per ground action.

``E`` is a number, a function term or arithmetic over them. A term's value comes from, in order:

1. the problem's ``:init`` (``(= (PickCost) 1)``, ``(= (Dist q0 q1) 3.5)``:
   numeric fluents that never change);
2. :attr:`CostSpec.values`, the seam through which a domain package's Python ``FUNCTIONS`` (PDDLStream's
   ``(:function ...)`` implementations) give concrete values, asked only for terms over original objects;
3. the function's optimistic value, for a term over optimistic objects (nothing is known of them before
   the streams run) or over a stream file's ``(:function ...)`` that no implementation supplied:
   :attr:`CostSpec.optimistic` (a value given for the job), else :attr:`CostSpec.opt_fn` (a domain
   package's PDDLStream ``FunctionInfo(opt_fn=...)``), else unit.
   (PDDLStream's own ``Function`` defaults to 0; unit keeps an optimistic move from being free, so the
   top-k order still counts actions.)

A term over original objects that none of these values is an error in the input (FD's translator would
stop on an assertion); the message says how to give it.

Both planners want integer costs: when every value in play is an integer they are used as they are (the
built-in families: cost 1 per action), otherwise all are scaled by :data:`COST_SCALE` and rounded up, as
PDDLStream does, and skeleton costs are divided back.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from services.planner.pddl.certainty import fluent_predicates
from services.planner.pddl.ground import FactIndex, Relaxed, match_conjunction
from services.planner.pddl.model import (
    ARITHMETIC,
    TOTAL_COST,
    Action,
    Domain,
    ExternalFunction,
    Formula,
    Problem,
    arithmetic,
    cost_expressions,
    is_number,
)
from services.planner.pddl.sexpr import to_text
from services.planner.pddl.writer import (
    COST_FUNCTION_PREFIX,
    cost_variables,
    needs_cost_functions,
    uses_costs,
)

FunctionValues = Callable[[str, tuple[str, ...]], float | None]
# (function, its argument names, which of them are optimistic) -> optimistic value, or None for the default
OptimisticFunction = Callable[[str, tuple[str, ...], tuple[bool, ...]], float | None]
UNIT = 1.0
COST_SCALE = 1000  # PDDLStream's: costs become integer thousandths when any of them is fractional


class CostError(ValueError):
    """A cost the input leaves undefined or makes negative (a user can fix it)."""


@dataclass
class CostSpec:
    """Where costs come from besides the PDDL: external functions, their values, their optimistic values."""

    functions: tuple[ExternalFunction, ...] = ()  # the stream file's (:function ...) declarations
    values: FunctionValues | None = (
        None  # concrete values for terms over original objects (issue 14's FUNCTIONS)
    )
    optimistic: dict[str, float] = field(
        default_factory=dict
    )  # function name -> optimistic value (default unit)
    opt_fn: OptimisticFunction | None = (
        None  # a domain package's FunctionInfo(opt_fn=...), after `optimistic`
    )


class CostModel:
    """Ground action costs (as the planners' integers) for one optimistic problem."""

    def __init__(
        self,
        dom: Domain,
        problem: Problem | None,
        spec: CostSpec | None,
        is_optimistic: Callable[[str], bool],
    ) -> None:
        self.spec = spec or CostSpec()
        self.uses_costs = uses_costs(dom)
        self.is_optimistic = is_optimistic
        self.init_values: dict[tuple[str, ...], float] = {}
        for fact in problem.numeric if problem is not None else ():
            term = tuple(fact[1])
            if term[0] != TOTAL_COST:
                self.init_values[term] = float(fact[2])
        self.external = {f.name for f in self.spec.functions}
        self.scale = 1 if self._integral(dom) else COST_SCALE

    def _integral(self, dom: Domain) -> bool:
        exprs = [e for a in dom.actions.values() for e in cost_expressions(a.effect)]
        literals = [e for e in exprs if isinstance(e, str)]
        if len(literals) == len(exprs):
            return all(float(e).is_integer() for e in literals)
        if (
            self.spec.values is not None
            or self.spec.opt_fn is not None
            or any("/" in to_text(e) for e in exprs)
        ):
            return False
        numbers = [*self.init_values.values(), *self.spec.optimistic.values()]
        numbers += [float(x) for e in exprs for x in _numbers(e)]
        return all(float(v).is_integer() for v in numbers)

    def term_value(self, term: tuple[str, ...], owner: str) -> float:
        value = self.init_values.get(term)
        if value is not None:
            return value
        args = term[1:]
        concrete = not any(self.is_optimistic(a) for a in args)
        if concrete and self.spec.values is not None:
            value = self.spec.values(term[0], args)
            if value is not None:
                if not math.isfinite(value) or value < 0:
                    raise CostError(
                        f"{owner}: the function value {to_text(term)} = {value} is not a non-negative number"
                    )
                return float(value)
        if not concrete or term[0] in self.external:
            return self._optimistic(term, owner)
        raise CostError(
            f"{owner}: the cost {to_text(term)} has no value; give it in the problem's :init as "
            f"(= {to_text(term)} N), or declare {term[0]} with a (:function ...) in the stream file"
        )

    def _optimistic(self, term: tuple[str, ...], owner: str) -> float:
        """A term's value before its arguments are computed: a given value, the package's opt_fn, unit."""
        if term[0] in self.spec.optimistic:
            return float(self.spec.optimistic[term[0]])
        if self.spec.opt_fn is not None:
            args = term[1:]
            value = self.spec.opt_fn(term[0], args, tuple(self.is_optimistic(a) for a in args))
            if value is not None:
                if not math.isfinite(value) or value < 0:
                    raise CostError(
                        f"{owner}: the optimistic value of {to_text(term)} (opt_fn) is {value}, not a "
                        "non-negative number"
                    )
                return float(value)
        return UNIT

    def value(self, expr: Formula | str, env: dict[str, str], owner: str) -> float:
        if isinstance(expr, str):
            return float(env.get(expr, expr)) if is_number(env.get(expr, expr)) else self._bad(expr, owner)
        if expr[0] in ARITHMETIC:
            vals = [self.value(e, env, owner) for e in expr[1:]]
            try:
                return arithmetic(expr[0], vals)
            except ZeroDivisionError:
                raise CostError(f"{owner}: division by zero in the cost {to_text(expr)}") from None
        return self.term_value(tuple(env.get(t, t) for t in (expr[0], *expr[1:])), owner)

    @staticmethod
    def _bad(expr: str, owner: str) -> float:
        raise CostError(f"{owner}: the cost {expr!r} is not a number")

    def action_cost(self, act: Action, env: dict[str, str]) -> int:
        """The planners' integer cost of ``act`` with arguments ``env``
        (unit when the domain has no costs)."""
        if not self.uses_costs:
            return 1
        owner = f"action {act.name}"
        total = sum(self.value(e, env, owner) for e in cost_expressions(act.effect))
        if total < 0:
            raise CostError(
                f"{owner} {' '.join(env.get(v, v) for v, _ in act.params)}: its cost {total:g} is negative"
            )
        return math.ceil(total * self.scale - 1e-9)

    def skeleton_cost(self, planner_cost: float) -> float:
        return planner_cost / self.scale

    def translator_values(self, dom: Domain, objects: dict[str, str], facts: FactIndex) -> list[str]:
        """``(= (etamp-cost-ACTION args) N)`` for every grounding of each action's cost variables that its
        static preconditions allow (see :func:`services.planner.pddl.writer.domain_text`)."""
        if not needs_cost_functions(dom):
            return []
        relaxed = Relaxed(dom, objects)
        fluents = fluent_predicates(dom)
        out: list[str] = []
        for act in dom.actions.values():
            if not any(True for _ in cost_expressions(act.effect)):
                continue
            cvars = cost_variables(act)
            types = dict(act.params)
            static = tuple(
                a
                for a in _top_atoms(act.precondition)
                if a[0] not in fluents
                and a[0] not in dom.derived
                and a[0] != "="
                and any(t in cvars for t in a[1:])
            )
            seen: set[tuple[str, ...]] = set()
            for env in match_conjunction(static, facts):
                for full in relaxed.complete(tuple((v, types.get(v, "object")) for v in cvars), env):
                    key = tuple(full[v] for v in cvars)
                    if key in seen:
                        continue
                    seen.add(key)
                    name = COST_FUNCTION_PREFIX + act.name
                    out.append(f"(= ({' '.join((name, *key))}) {self.action_cost(act, full)})")
        return out


def _numbers(expr: Formula | str) -> Iterable[str]:
    if isinstance(expr, str):
        if is_number(expr):
            yield expr
    elif expr and expr[0] in ARITHMETIC:
        for e in expr[1:]:
            yield from _numbers(e)


def _top_atoms(f: Formula) -> list[Formula]:
    """Positive atoms of the top-level conjunction (nested ``and`` flattened)."""
    if not isinstance(f, tuple) or not f:
        return []
    if f[0] == "and":
        return [a for part in f[1:] for a in _top_atoms(part)]
    if f[0] in ("not", "or", "imply", "exists", "forall", "when"):
        return []
    return [f]


__all__ = [
    "COST_SCALE",
    "CostError",
    "CostModel",
    "CostSpec",
    "FunctionValues",
    "OptimisticFunction",
    "uses_costs",
]
