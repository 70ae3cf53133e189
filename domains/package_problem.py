"""A domain package's problem from Python: PDDLStream's ``(init, goal)`` as PDDL problem text plus values.

A package's ``PROBLEMS`` maps a name to a function (or is a list of functions, named by ``__name__``)
that returns ``(init, goal)`` as a PDDLStream example builds them: facts as tuples whose arguments are
any values (``("Pose", "A", np.array([-2, 0]))``), numeric facts as ``Equal(("Cost",), 1)``, the goal
a fact or a formula of ``And``, ``Or``, ``Not``, ``Imply``, ``Exists``, ``ForAll`` (domains.pddlstream).
It may return ``Problem(init, goal, context)`` instead, whose ``context`` holds values that are no object
(what ``make_world`` needs: PDDLStream's per-problem data).

:func:`python_problem` turns it into what every other problem is (and is checked the same way after):

- a string that is a PDDL name stands for the object of that name (its value is the string itself);
- any other value becomes an object of its own, named after the first predicate it appears in
  (``pose1``, ``conf2``): one object per value as PDDLStream's ``Object.from_value`` makes them (equal
  hashable values share one; a numpy array is one object per array, so the same array twice is one
  object and two equal arrays are two);
- values travel as JSON (numpy arrays as lists; a package with ``NUMPY = True`` gets them back as arrays).

The function runs with Python's ``random`` and numpy's global generator seeded from ``seed``, so a problem
that samples its initial state (PDDLStream's ``cook``) is the same problem for the same seed.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

from domains.package import DomainPackage, PackageError, jsonable, seeded

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")
CONNECTIVES = ("and", "or", "not", "imply")
QUANTIFIERS = ("exists", "forall")


def python_problem(package: DomainPackage, name: str, seed: int = 0) -> tuple[str, dict[str, Any]]:
    """(PDDL problem text, values) of ``PROBLEMS[name]`` run with ``seed``."""
    fn = package.problems.get(name)
    if fn is None:
        known = ", ".join(package.problems) or "none (the package has no PROBLEMS)"
        raise PackageError(
            f"domain package {package.name!r} has no problem {name!r} in PROBLEMS (it has: {known})"
        )
    with seeded(seed):
        try:
            made = fn()
        except Exception as exc:
            raise PackageError(
                f"PROBLEMS[{name!r}] of domain package {package.name!r} raised {type(exc).__name__}: {exc}"
            ) from exc
    init, goal, context = _unpack(package, name, made)
    return to_pddl(package, name, init, goal, context)


def _unpack(package: DomainPackage, name: str, made: Any) -> tuple[Sequence[Any], Any, Mapping[str, Any]]:
    if isinstance(made, tuple) and len(made) in (2, 3):
        context = made[2] if len(made) == 3 else {}
        if isinstance(context, Mapping) and isinstance(made[0], list | tuple):
            return made[0], made[1], context
    raise PackageError(
        f"PROBLEMS[{name!r}] of domain package {package.name!r} returned {type(made).__name__}; return "
        "(init, goal), or Problem(init, goal, context) from domains.pddlstream"
    )


class _Objects:
    """Values -> PDDL object names, PDDLStream's way (by value when hashable, else by identity)."""

    def __init__(self, taken: set[str]) -> None:
        self.names: dict[Any, str] = {}
        self.values: dict[str, Any] = {}
        self.order: list[str] = []
        self.taken = taken  # lower-case names in use (the domain's constants)
        self.stems: dict[str, int] = {}
        self.keep: list[Any] = []  # unhashable values stay alive, so their ids stay theirs

    def name(self, value: Any, stem: str) -> str:
        if isinstance(value, str) and _NAME.match(value) and not value.startswith("?"):
            low = value.lower()
            if low in self.values and self.values[low] != value:
                raise PackageError(
                    f"the problem names {self.values[low]!r} and {value!r}: PDDL names ignore case"
                )
            if low not in self.values:
                self.values[low] = value
                if low not in self.taken:
                    self.order.append(low)
            return low
        key = _identity(value)
        if key not in self.names:
            self.keep.append(value)
            base = re.sub(r"[^a-z0-9]", "", stem.lower()) or "v"
            base = base if base[0].isalpha() else f"v{base}"
            while True:
                self.stems[base] = self.stems.get(base, 0) + 1
                new = f"{base}{self.stems[base]}"
                if new not in self.values and new not in self.taken:
                    break
            self.names[key] = new
            self.values[new] = value
            self.order.append(new)
        return self.names[key]


def _identity(value: Any) -> Any:
    try:
        hash(value)
    except TypeError:
        return ("id", id(value))
    return ("value", type(value).__name__, value)


def to_pddl(
    package: DomainPackage, name: str, init: Sequence[Any], goal: Any, context: Mapping[str, Any] = {}
) -> tuple[str, dict[str, Any]]:
    """The PDDL problem text and the values of a Python ``(init, goal)`` over the package's domain."""
    from services.planner.pddl.reader import parse_domain

    domain = parse_domain(package.domain_text, str(package.domain_pddl))
    objects = _Objects({c.lower() for c, _ in domain.constants})
    facts = [_fact(objects, f, i) for i, f in enumerate(init)]
    goal_text = _formula(objects, goal, "the goal")
    values: dict[str, Any] = {}
    for obj, value in objects.values.items():
        if isinstance(value, str) and value == obj:
            continue  # a name that stands for itself
        values[obj] = _json(value, f"the value of {obj}")
    for key, value in context.items():
        low = str(key).lower()
        if low in objects.values:
            raise PackageError(f"the problem's context value {key!r} has the name of an object; rename it")
        values[low] = _json(value, f"the context value {key!r}")
    numeric = any(f.startswith("(= ") for f in facts)
    if "total-cost" in domain.function_params and not any("(total-cost)" in f for f in facts):
        facts.append("(= (total-cost) 0)")
        numeric = True
    problem = re.sub(r"[^a-z0-9_\-]", "-", name.lower()) or "problem"
    lines = [f"(define (problem {problem}) (:domain {domain.name})"]
    lines.append("  (:objects " + " ".join(objects.order) + ")")
    lines.append("  (:init")
    lines += [f"    {f}" for f in facts]
    lines.append("  )")
    lines.append(f"  (:goal {goal_text})")
    if numeric and "total-cost" in domain.function_params:
        lines.append("  (:metric minimize (total-cost))")
    return "\n".join(lines) + ")\n", values


def _fact(objects: _Objects, fact: Any, i: int) -> str:
    where = f"init[{i}]"
    if not isinstance(fact, list | tuple) or not fact or not isinstance(fact[0], str):
        raise PackageError(f"{where} is {_short(fact)}; a fact is a tuple (predicate, value, ...)")
    if fact[0] == "=":
        return _numeric(objects, fact, where)
    return _atom(objects, fact, where)


def _numeric(objects: _Objects, fact: Sequence[Any], where: str) -> str:
    if len(fact) != 3 or not isinstance(fact[1], list | tuple) or not fact[1]:
        raise PackageError(
            f"{where} is {_short(fact)}; a numeric fact is Equal((function, value, ...), number)"
        )
    number = fact[2]
    if isinstance(number, bool) or not isinstance(number, int | float) or not math.isfinite(number):
        try:
            number = float(number)  # a numpy number
        except (TypeError, ValueError):
            raise PackageError(f"{where}: {_short(fact[2])} is not a number") from None
    return f"(= {_atom(objects, fact[1], where)} {number:g})"


def _atom(objects: _Objects, atom: Sequence[Any], where: str, bound: frozenset[str] = frozenset()) -> str:
    pred = atom[0]
    if not isinstance(pred, str) or not _NAME.match(pred):
        raise PackageError(f"{where}: {_short(pred)} is not a predicate name")
    args = []
    for value in atom[1:]:
        if isinstance(value, str) and value.startswith("?"):
            if value not in bound:
                raise PackageError(f"{where}: the variable {value} is not bound by an Exists or ForAll")
            args.append(value)
        else:
            args.append(objects.name(value, pred))
    return "(" + " ".join([pred, *args]) + ")"


def _formula(objects: _Objects, f: Any, where: str, bound: frozenset[str] = frozenset()) -> str:
    if not isinstance(f, list | tuple) or not f or not isinstance(f[0], str):
        raise PackageError(f"{where} is {_short(f)}; use a fact tuple or And/Or/Not/... of them")
    head = f[0].lower()
    if head in CONNECTIVES:
        return "(" + " ".join([head, *(_formula(objects, x, where, bound) for x in f[1:])]) + ")"
    if head in QUANTIFIERS:
        if len(f) != 3:
            raise PackageError(f"{where}: {head} takes (variables, formula)")
        params = [str(v) for v in f[1]]
        names = frozenset(v for v in params if v.startswith("?"))
        inner = _formula(objects, f[2], where, bound | names)
        return f"({head} ({' '.join(params)}) {inner})"
    if head == "=":
        if len(f) != 3:
            raise PackageError(f"{where}: = takes two values")
        return _atom(objects, ("eq", *f[1:]), where, bound).replace("(eq", "(=", 1)
    return _atom(objects, f, where, bound)


def _json(value: Any, what: str) -> Any:
    out = jsonable(value)
    try:
        json.dumps(out, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise PackageError(
            f"{what} ({_short(value)}) is not JSON ({exc}); values travel between processes as JSON"
        ) from None
    return out


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
