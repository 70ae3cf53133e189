"""The PDDL / PDDLStream model: domains, stream declarations, problems, and helpers over their formulas.

Formulas stay as trees of lower-cased strings (``("and", ("AtPose", "?b", "?p"), ("not", ...))``), which
is what both the grounding code and the PDDL writer want; parsed ones are :class:`FTuple`, tuples that also
remember their source line, so checks made after parsing can still name it. Supported: ``:typing``,
``:equality``, ``:negative-preconditions``, ``:disjunctive-preconditions``, quantifiers and ``imply``,
``:derived-predicates``, conditional effects, and ``:action-costs``: ``(increase (total-cost) E)`` with ``E``
a number, a function term (``(Dist ?q1 ?q2)``, valued by ``(= (Dist a b) 3)`` in ``:init`` or by a stream
file's ``(:function ...)``) or arithmetic over them. From PDDLStream's stream files: ``:stream``, ``:rule``
(a stream without outputs that always holds) and ``:function``.

The parsers are in :mod:`.reader`, the checks they and :func:`~.checks.check_problem` make in :mod:`.checks`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

Formula = tuple[Any, ...]  # nested tuples of str (an atom: ("AtPose", "?b", "?p"))
TypedList = tuple[tuple[str, str], ...]  # ((name, type), ...)

CONNECTIVES = ("and", "or", "not", "imply", "exists", "forall", "when")
NUMERIC_EFFECTS = ("increase", "decrease", "assign", "scale-up", "scale-down")
ARITHMETIC = ("+", "-", "*", "/")
TOTAL_COST = "total-cost"


class PddlWarning(UserWarning):
    """A construct that is accepted but ignored (e.g. a stream's ``:fluents``)."""


class FTuple(tuple[Any, ...]):
    """A parsed formula: a tuple that remembers the line it came from (equal and hashed as a tuple)."""

    line: int


def arithmetic(op: str, vals: Sequence[float]) -> float:
    """PDDL's ``+ - * /`` over evaluated operands (``-`` with one operand negates); ZeroDivisionError on
    a zero divisor, for the caller to name its owner."""
    if op == "+":
        return sum(vals)
    if op == "*":
        return math.prod(vals)
    if op == "-":
        return -vals[0] if len(vals) == 1 else vals[0] - sum(vals[1:])
    out = vals[0]
    for v in vals[1:]:
        if v == 0:
            raise ZeroDivisionError(op)
        out /= v
    return out


def is_number(s: object) -> bool:
    if not isinstance(s, str):
        return False
    try:
        float(s)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class Predicate:
    name: str
    params: TypedList

    @property
    def arity(self) -> int:
        return len(self.params)


@dataclass(frozen=True)
class Action:
    name: str
    params: TypedList
    precondition: Formula
    effect: Formula


@dataclass(frozen=True)
class Axiom:
    """A derived predicate: ``head`` holds when ``body`` does (``params`` are the head's variables)."""

    name: str
    params: TypedList
    body: Formula


@dataclass
class Domain:
    name: str
    requirements: tuple[str, ...] = ()
    types: dict[str, str] = field(default_factory=dict)  # type -> parent
    constants: TypedList = ()
    predicates: dict[str, Predicate] = field(default_factory=dict)
    functions: tuple[Formula | str, ...] = ()  # the raw ``(:functions ...)`` items (``- number`` too)
    axioms: tuple[Axiom, ...] = ()
    actions: dict[str, Action] = field(default_factory=dict)
    function_params: dict[str, TypedList] = field(default_factory=dict)  # declared numeric functions

    @property
    def typed(self) -> bool:
        return bool(self.types)

    @property
    def derived(self) -> set[str]:
        return {a.name for a in self.axioms}


@dataclass(frozen=True)
class Stream:
    """``(:stream name :inputs (...) :domain F :outputs (...) :certified F)`` (PDDLStream).

    A ``(:rule :inputs ... :domain ... :certified ...)`` is a stream without outputs that always succeeds
    (PDDLStream's semantics); ``is_rule`` marks it, and it is never a step of a skeleton: nothing has to
    evaluate it, only what its ``:domain`` needs has to be in place."""

    name: str
    inputs: tuple[str, ...]
    domain: tuple[Formula, ...]  # conjunction of atoms over the inputs
    outputs: tuple[str, ...]
    certified: tuple[Formula, ...]  # conjunction of atoms over inputs and outputs
    is_rule: bool = False
    # ``:fluents (AtPose ...)``: predicates whose current facts the stream's implementation is given (the
    # optimistic expansion still treats the stream as fluent-free, as PDDLStream's does)
    fluents: tuple[str, ...] = ()

    @property
    def is_test(self) -> bool:
        """A stream that checks its inputs rather than producing objects (it may fail for given inputs)."""
        return not self.outputs and not self.is_rule


@dataclass(frozen=True)
class ExternalFunction:
    """A stream file's ``(:function (Name ?x ...) DOMAIN)``: a numeric function computed in Python (the
    domain package's ``FUNCTIONS``) for arguments satisfying ``domain``."""

    name: str
    params: tuple[str, ...]
    domain: tuple[Formula, ...]
    line: int = 0


@dataclass
class StreamFile:
    """Everything a PDDLStream stream file declares: streams (rules included) and external functions."""

    streams: list[Stream]
    functions: tuple[ExternalFunction, ...] = ()


@dataclass
class Problem:
    name: str
    domain_name: str
    objects: TypedList
    init: tuple[Formula, ...]  # atoms; numeric ``(= (f ...) v)`` entries are kept apart in ``numeric``
    goal: Formula
    numeric: tuple[Formula, ...] = ()
    metric: Formula | None = None
    domain_line: int = 0  # line of ``(:domain NAME)`` (0: absent)


# ----------------------------------------------------------------------------------------------------------
# formula helpers


def atoms_of(formula: Formula | str) -> Iterator[Formula]:
    """Every predicate atom of a formula (not equality, not numeric expressions)."""
    if not isinstance(formula, tuple) or not formula:
        return
    head = formula[0]
    if head in ("and", "or", "not", "imply"):
        for f in formula[1:]:
            yield from atoms_of(f)
    elif head in ("exists", "forall"):
        if len(formula) == 3:
            yield from atoms_of(formula[2])
    elif head == "when":
        for f in formula[1:]:
            yield from atoms_of(f)
    elif head in (*NUMERIC_EFFECTS, "=", *ARITHMETIC, "<", ">", "<=", ">="):
        return
    else:
        yield formula


def variables(items: Iterable[Any]) -> TypedList:
    """``(?a ?b - t ?c)`` as a tuple of strings -> ((?a, t), (?b, t), (?c, object))."""
    out: list[tuple[str, str]] = []
    pending: list[str] = []
    items = list(items)
    i = 0
    while i < len(items):
        if items[i] == "-" and i + 1 < len(items):
            typ = items[i + 1] if isinstance(items[i + 1], str) else "object"
            out += [(p, typ) for p in pending]
            pending = []
            i += 2
        else:
            pending.append(items[i])
            i += 1
    return tuple(out + [(p, "object") for p in pending])


def cost_effects(effect: Formula) -> Iterator[Formula]:
    """Every ``(increase (total-cost) E)`` of an effect (outside conditional effects)."""
    if not isinstance(effect, tuple) or not effect:
        return
    if effect[0] == "and":
        for e in effect[1:]:
            yield from cost_effects(e)
    elif effect[0] == "increase" and len(effect) == 3 and is_total_cost(effect[1]):
        yield effect


def cost_expressions(effect: Formula) -> Iterator[Formula | str]:
    """The ``E`` of every ``(increase (total-cost) E)`` of an effect (outside conditional effects)."""
    for e in cost_effects(effect):
        yield e[2]


def is_total_cost(term: object) -> bool:
    return isinstance(term, tuple) and tuple(term) == (TOTAL_COST,)


def function_terms(expr: Formula | str) -> Iterator[Formula]:
    """The function terms ``(F args...)`` of a numeric expression."""
    if isinstance(expr, tuple) and expr:
        if expr[0] in ARITHMETIC:
            for e in expr[1:]:
                yield from function_terms(e)
        else:
            yield expr


def free_variables(f: Formula | str, bound: frozenset[str]) -> Iterator[tuple[str, Formula]]:
    """(variable, innermost formula using it) for every variable not bound by ``bound`` or a quantifier."""
    if isinstance(f, str):
        return
    if not f:
        return
    head = f[0]
    if head in ("exists", "forall") and len(f) == 3:
        inner = bound | {v for v, _ in variables(f[1])}
        yield from free_variables(f[2], inner)
        return
    for x in f[1:] if isinstance(head, str) else f:
        if isinstance(x, str):
            if x.startswith("?") and x not in bound:
                yield x, f
        else:
            yield from free_variables(x, bound)
