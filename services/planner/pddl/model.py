"""The PDDL / PDDLStream model: domains, stream declarations, problems, and their parsers.

Formulas stay as trees of lower-cased strings (``("and", ("AtPose", "?b", "?p"), ("not", ...))``), which
is what both the grounding code and the PDDL writer want; parsed ones are :class:`FTuple`, tuples that also
remember their source line, so checks made after parsing can still name it. Supported: ``:typing``,
``:equality``, ``:negative-preconditions``, ``:disjunctive-preconditions``, quantifiers and ``imply``,
``:derived-predicates``, conditional effects, and ``:action-costs``: ``(increase (total-cost) E)`` with ``E``
a number, a function term (``(Dist ?q1 ?q2)``, valued by ``(= (Dist a b) 3)`` in ``:init`` or by a stream
file's ``(:function ...)``) or arithmetic over them. From PDDLStream's stream files: ``:stream``, ``:rule``
(a stream without outputs that always holds) and ``:function``.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from services.planner.pddl.sexpr import (
    PddlSyntaxError,
    SExpr,
    SList,
    Sym,
    line_of,
    parse_sexprs,
    read_source,
    to_text,
)

Formula = tuple  # nested tuples of str
TypedList = tuple[tuple[str, str], ...]  # ((name, type), ...)

CONNECTIVES = ("and", "or", "not", "imply", "exists", "forall", "when")
NUMERIC_EFFECTS = ("increase", "decrease", "assign", "scale-up", "scale-down")
ARITHMETIC = ("+", "-", "*", "/")
TOTAL_COST = "total-cost"


class PddlWarning(UserWarning):
    """A construct that is accepted but ignored (e.g. a stream's ``:fluents``)."""


class FTuple(tuple):
    """A parsed formula: a tuple that remembers the line it came from (equal and hashed as a tuple)."""

    line: int


def freeze(expr: SExpr) -> Formula | str:
    if isinstance(expr, list):
        out = FTuple(freeze(e) for e in expr)
        out.line = expr.line
        return out
    return str(expr)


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
    functions: tuple[Formula, ...] = ()  # the raw ``(:functions ...)`` items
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


_atoms = atoms_of  # kept for callers of the old name


def variables(items) -> TypedList:
    """``(?a ?b - t ?c)`` as a tuple of strings -> ((?a, t), (?b, t), (?c, object))."""
    out, pending = [], []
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
    elif effect[0] == "increase" and len(effect) == 3 and _is_total_cost(effect[1]):
        yield effect


def cost_expressions(effect: Formula) -> Iterator[Formula | str]:
    """The ``E`` of every ``(increase (total-cost) E)`` of an effect (outside conditional effects)."""
    for e in cost_effects(effect):
        yield e[2]


def _is_total_cost(term: object) -> bool:
    return isinstance(term, tuple) and tuple(term) == (TOTAL_COST,)


def function_terms(expr: Formula | str) -> Iterator[Formula]:
    """The function terms ``(F args...)`` of a numeric expression."""
    if isinstance(expr, tuple) and expr:
        if expr[0] in ARITHMETIC:
            for e in expr[1:]:
                yield from function_terms(e)
        else:
            yield expr


def _free_variables(f: Formula | str, bound: frozenset[str]) -> Iterator[tuple[str, Formula]]:
    """(variable, innermost formula using it) for every variable not bound by ``bound`` or a quantifier."""
    if isinstance(f, str):
        return
    if not f:
        return
    head = f[0]
    if head in ("exists", "forall") and len(f) == 3:
        inner = bound | {v for v, _ in variables(f[1])}
        yield from _free_variables(f[2], inner)
        return
    for x in f[1:] if isinstance(head, str) else f:
        if isinstance(x, str):
            if x.startswith("?") and x not in bound:
                yield x, f
        else:
            yield from _free_variables(x, bound)


# ----------------------------------------------------------------------------------------------------------
# parsing helpers


class _Reader:
    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, where: object, message: str) -> PddlSyntaxError:
        return PddlSyntaxError(self.file, line_of(where, 1), message)

    def expect_list(self, expr: SExpr, what: str) -> SList:
        if not isinstance(expr, SList):
            raise self.fail(expr, f"expected {what} in parentheses, found {expr!r}")
        return expr

    def expect_sym(self, expr: SExpr, what: str) -> Sym:
        if not isinstance(expr, Sym):
            raise self.fail(expr, f"expected {what}, found a parenthesised list")
        return expr

    def define(self, text: str, kind: str) -> tuple[Sym, list[SList]]:
        exprs = parse_sexprs(text, self.file)
        if not exprs:
            raise PddlSyntaxError(self.file, 1, f"expected '(define ({kind} NAME) ...)', found an empty file")
        if len(exprs) > 1:
            first = exprs[0]
            end = f" (the '(define' closes on line {first.end})" if isinstance(first, SList) else ""
            raise self.fail(exprs[1], f"expected end of file after the '(define ...)' form{end}")
        top = self.expect_list(exprs[0], f"'(define ({kind} NAME) ...)'")
        if len(top) < 2 or top[0] != "define":
            raise self.fail(top, f"expected '(define ({kind} NAME) ...)'")
        head = self.expect_list(top[1], f"'({kind} NAME)'")
        if len(head) != 2 or head[0] != kind or not isinstance(head[1], Sym):
            raise self.fail(head, f"expected '({kind} NAME)' after 'define', found {to_text(head)}")
        sections = [self.expect_list(s, "a section such as '(:requirements ...)'") for s in top[2:]]
        for s in sections:
            if not s or not isinstance(s[0], Sym) or not s[0].startswith(":"):
                raise self.fail(s, f"expected a section keyword such as ':action', found {to_text(s)[:40]}")
        return head[1], sections

    def typed_list(self, items: list, what: str, var: bool) -> TypedList:
        out: list[tuple[str, str]] = []
        pending: list[str] = []
        i = 0
        while i < len(items):
            tok = items[i]
            if isinstance(tok, SList):
                raise self.fail(tok, f"expected a {what} name, found a parenthesised list")
            if tok == "-":
                if i + 1 >= len(items):
                    raise self.fail(tok, f"expected a type after '-' in the {what} list")
                typ = items[i + 1]
                typ = "object" if isinstance(typ, SList) else str(typ)  # (either a b): treated as object
                if not pending:
                    raise self.fail(tok, f"expected a {what} name before '- {typ}'")
                out.extend((p, typ) for p in pending)
                pending = []
                i += 2
                continue
            if var and not tok.startswith("?"):
                raise self.fail(tok, f"expected a variable ('?name') in the {what} list, found {tok!r}")
            if not var and tok.startswith("?"):
                raise self.fail(tok, f"expected a {what} name, found the variable {tok!r}")
            pending.append(str(tok))
            i += 1
        out.extend((p, "object") for p in pending)
        names = [n for n, _ in out]
        for n in names:
            if names.count(n) > 1:
                raise self.fail(items[0] if items else None, f"{n!r} appears twice in the {what} list")
        return tuple(out)


def _keyword_args(reader: _Reader, items: list, where: SList) -> dict[str, SExpr]:
    out: dict[str, SExpr] = {}
    i = 0
    while i < len(items):
        key = items[i]
        if not isinstance(key, Sym) or not key.startswith(":"):
            raise reader.fail(key if isinstance(key, Sym) else where,
                              f"expected a keyword such as ':parameters', found {to_text(key)[:40]}")
        if i + 1 >= len(items):
            raise reader.fail(key, f"expected a value after {key}")
        if str(key) in out:
            raise reader.fail(key, f"{key} is given twice")
        out[str(key)] = items[i + 1]
        i += 2
    return out


def _conjuncts(reader: _Reader, expr: SExpr | None, what: str) -> tuple[Formula, ...]:
    if expr is None:
        return ()
    lst = reader.expect_list(expr, what)
    if not lst:
        return ()
    atoms = lst[1:] if lst[0] == "and" else [lst]
    out = []
    for a in atoms:
        a = reader.expect_list(a, f"an atom in {what}")
        if not a or not isinstance(a[0], Sym) or a[0] in CONNECTIVES:
            raise reader.fail(a, f"expected a conjunction of plain atoms in {what}, found {to_text(a)[:60]}")
        for arg in a[1:]:
            if isinstance(arg, SList):
                raise reader.fail(arg, f"expected object names or variables in {what}, found {to_text(arg)[:40]}")
        out.append(freeze(a))
    return tuple(out)


# ----------------------------------------------------------------------------------------------------------
# domain


def parse_domain(text: str, file: str = "domain.pddl") -> Domain:
    r = _Reader(file)
    name, sections = r.define(text, "domain")
    dom = Domain(str(name))
    for sec in sections:
        key = sec[0]
        if key == ":requirements":
            dom.requirements = tuple(str(r.expect_sym(x, "a requirement")) for x in sec[1:])
        elif key == ":types":
            for t, parent in r.typed_list(sec[1:], "type", var=False):
                dom.types[t] = parent
            dom.types.setdefault("object", "")
        elif key == ":constants":
            dom.constants = r.typed_list(sec[1:], "constant", var=False)
        elif key == ":predicates":
            for p in sec[1:]:
                p = r.expect_list(p, "a predicate declaration '(Name ?x ...)'")
                if not p or not isinstance(p[0], Sym):
                    raise r.fail(p, "expected a predicate name")
                dom.predicates[str(p[0])] = Predicate(str(p[0]), r.typed_list(p[1:], "parameter", var=True))
        elif key == ":functions":
            dom.functions = tuple(freeze(f) for f in sec[1:])
            dom.function_params.update(_function_declarations(r, sec))
        elif key == ":derived":
            if len(sec) != 3:
                raise r.fail(sec, "expected '(:derived (Name ?x ...) FORMULA)'")
            head = r.expect_list(sec[1], "the derived predicate '(Name ?x ...)'")
            if not head or not isinstance(head[0], Sym):
                raise r.fail(head, "expected the derived predicate's name")
            dom.axioms = (*dom.axioms, Axiom(str(head[0]), r.typed_list(head[1:], "parameter", var=True), freeze(sec[2])))
        elif key == ":action":
            if len(sec) < 2 or not isinstance(sec[1], Sym):
                raise r.fail(sec, "expected an action name after ':action'")
            if str(sec[1]) in dom.actions:
                raise r.fail(sec, f"action {sec[1]} is defined twice")
            kw = _keyword_args(r, sec[2:], sec)
            for k in kw:
                if k not in (":parameters", ":precondition", ":effect"):
                    raise r.fail(kw[k] if isinstance(kw[k], SList) else sec,
                                 f"action {sec[1]}: unknown keyword {k}; expected :parameters, :precondition or :effect")
            params = r.typed_list(r.expect_list(kw.get(":parameters", SList([], sec.line)), "':parameters (...)'"),
                                  "parameter", var=True)
            pre = freeze(kw[":precondition"]) if ":precondition" in kw else ("and",)
            eff = freeze(kw[":effect"]) if ":effect" in kw else ("and",)
            for what, f in (("precondition", pre), ("effect", eff)):
                if isinstance(f, str):
                    raise r.fail(kw[f":{what}"], f"action {sec[1]}: expected a formula in parentheses after :{what}, found {f!r}")
            dom.actions[str(sec[1])] = Action(str(sec[1]), params, pre, eff)
        else:
            raise r.fail(sec, f"unknown domain section {key}; expected :requirements, :types, :constants, :predicates, "
                              ":functions, :derived or :action")
    for ax in dom.axioms:  # derived predicates must be declared too (FD insists)
        if ax.name not in dom.predicates:
            dom.predicates[ax.name] = Predicate(ax.name, ax.params)
    _check_domain(r, dom, sections)
    return dom


def _function_declarations(r: _Reader, sec: SList) -> dict[str, TypedList]:
    out: dict[str, TypedList] = {}
    items = list(sec[1:])
    i = 0
    while i < len(items):
        f = items[i]
        if isinstance(f, Sym):
            if f == "-" and i + 1 < len(items):  # "- number" after a declaration
                i += 2
                continue
            raise r.fail(f, f"expected a function declaration '(Name ?x ...)', found {f!r}")
        if not f or not isinstance(f[0], Sym):
            raise r.fail(f, "expected a function name")
        out[str(f[0])] = r.typed_list(f[1:], "parameter", var=True)
        i += 1
    return out


def _check_atom(file: str, dom: Domain, atom: Formula, owner: str, where: int, declared: bool = True) -> None:
    """Arguments are names, the arity is the declared one; ``declared``: the predicate must be declared
    already (effects; conditions may use predicates only the stream file certifies, checked later)."""
    line = line_of(atom, where)
    if any(not isinstance(a, str) for a in atom[1:]):
        raise PddlSyntaxError(file, line, f"{owner}: expected object names or variables in {to_text(atom)[:60]}")
    pred = dom.predicates.get(atom[0])
    if pred is None:
        if declared:
            raise PddlSyntaxError(file, line, f"{owner} uses undeclared predicate {atom[0]!r}; declare it in :predicates")
        return
    if pred.arity != len(atom) - 1:
        raise PddlSyntaxError(file, line, f"{owner}: {atom[0]} expects {pred.arity} arguments, got {len(atom) - 1}")


def _condition_atoms(dom: Domain) -> Iterator[tuple[Formula, str, int]]:
    """(atom, owner, fallback line) for every atom of a precondition, a conditional effect's condition or an
    axiom body."""
    for act in dom.actions.values():
        for atom in atoms_of(act.precondition):
            yield atom, f"action {act.name}", line_of(act.precondition, 1)
        for cond in _effect_conditions(act.effect):
            for atom in atoms_of(cond):
                yield atom, f"action {act.name}", line_of(cond, 1)
    for ax in dom.axioms:
        for atom in atoms_of(ax.body):
            yield atom, f"derived predicate {ax.name}", line_of(ax.body, 1)


def _effect_conditions(eff: Formula) -> Iterator[Formula]:
    if isinstance(eff, tuple) and eff:
        if eff[0] == "when" and len(eff) == 3:
            yield eff[1]
        elif eff[0] in ("and", "forall"):
            for e in eff[1:]:
                yield from _effect_conditions(e)


def _effect_atoms(eff: Formula) -> Iterator[Formula]:
    if isinstance(eff, tuple) and eff:
        if (eff[0] == "when" and len(eff) == 3) or (eff[0] == "forall" and len(eff) == 3):
            yield from _effect_atoms(eff[2])
        elif eff[0] in ("and", "not"):
            for e in eff[1:]:
                yield from _effect_atoms(e)
        elif eff[0] not in (*NUMERIC_EFFECTS, "="):
            yield eff


def _check_domain(r: _Reader, dom: Domain, sections: list[SList]) -> None:
    lines = {str(s[1]): s.line for s in sections if s[0] == ":action" and len(s) > 1}
    for atom, owner, where in _condition_atoms(dom):
        _check_atom(r.file, dom, atom, owner, where, declared=False)
    for act in dom.actions.values():
        owner, where = f"action {act.name}", lines.get(act.name, 1)
        params = frozenset(v for v, _ in act.params)
        for atom in _effect_atoms(act.effect):
            _check_atom(r.file, dom, atom, owner, where)
        _check_cost_placement(r.file, act.effect, owner, where, top=True)
        for f in (act.precondition, act.effect):
            for var, inner in _free_variables(f, params):
                raise PddlSyntaxError(r.file, line_of(inner, where), f"{owner} uses {var}, which is neither one of its "
                                                                     "parameters nor bound by exists/forall")
        for inc in cost_effects(act.effect):
            _check_cost(r, dom, inc[2], owner, line_of(inc[2], line_of(inc, where)))
    for ax in dom.axioms:
        for var, inner in _free_variables(ax.body, frozenset(v for v, _ in ax.params)):
            raise PddlSyntaxError(r.file, line_of(inner, 1), f"derived predicate {ax.name} uses {var}, which is "
                                                             "neither one of its parameters nor bound by exists/forall")


def _check_cost_placement(file: str, eff: Formula, owner: str, where: int, top: bool) -> None:
    """``(increase (total-cost) E)`` is supported at the top of an effect (or in its ``and``), not inside a
    conditional or universal effect, and no other numeric effect is."""
    if not isinstance(eff, tuple) or not eff:
        return
    head = eff[0]
    if head == "and":
        for e in eff[1:]:
            _check_cost_placement(file, e, owner, where, top)
    elif head in ("when", "forall") and len(eff) == 3:
        _check_cost_placement(file, eff[2], owner, where, False)
    elif head in NUMERIC_EFFECTS:
        line = line_of(eff, where)
        if head != "increase" or not _is_total_cost(eff[1]):
            raise PddlSyntaxError(file, line, f"{owner}: {to_text(eff)[:60]}: only (increase (total-cost) ...) is "
                                              "supported among numeric effects")
        if not top:
            raise PddlSyntaxError(file, line, f"{owner}: an action cost inside a conditional or universal effect is "
                                              "not supported; give the cost at the top of the effect")


def _check_cost(r: _Reader, dom: Domain, expr: Formula | str, owner: str, line: int) -> None:
    if isinstance(expr, str):
        if not is_number(expr):
            raise PddlSyntaxError(r.file, line, f"{owner}: the cost {expr!r} is neither a number nor a function term")
        if float(expr) < 0:
            raise PddlSyntaxError(r.file, line, f"{owner}: the cost {expr} is negative; action costs must be >= 0")
        return
    if expr and expr[0] in ARITHMETIC:
        if len(expr) < 3 and expr[0] != "-":
            raise PddlSyntaxError(r.file, line, f"{owner}: ({expr[0]} ...) needs two operands in {to_text(expr)}")
        for e in expr[1:]:
            _check_cost(r, dom, e, owner, line_of(e, line))
        return
    for arg in expr[1:]:
        if not isinstance(arg, str):
            raise PddlSyntaxError(r.file, line, f"{owner}: nested terms are not supported in the cost {to_text(expr)}")


# ----------------------------------------------------------------------------------------------------------
# streams


def parse_stream_file(text: str, file: str = "stream.pddl") -> StreamFile:
    r = _Reader(file)
    _name, sections = r.define(text, "stream")
    streams: list[Stream] = []
    functions: list[ExternalFunction] = []
    names: set[str] = set()
    rules = 0
    for sec in sections:
        key = sec[0]
        if key == ":function":
            functions.append(_external_function(r, sec))
            continue
        if key in (":predicate", ":optimizer", ":wild-stream"):
            warnings.warn(f"{file}:{sec.line}: {key} is not used by the skeleton planner; ignored", PddlWarning, stacklevel=2)
            continue
        if key not in (":stream", ":rule"):
            raise r.fail(sec, f"unknown stream section {key}; expected :stream, :rule or :function")
        if key == ":rule":
            rules += 1
            name, rest = f"rule-{rules}", sec[1:]
        else:
            if len(sec) < 2 or not isinstance(sec[1], Sym) or sec[1].startswith(":"):
                raise r.fail(sec, "expected a stream name after ':stream'")
            name, rest = str(sec[1]), sec[2:]
            if name in names:
                raise r.fail(sec, f"stream {name!r} is declared twice")
            names.add(name)
        what = "rule" if key == ":rule" else f"stream {name}"
        kw = _keyword_args(r, rest, sec)
        allowed = (":inputs", ":domain", ":certified") if key == ":rule" else (":inputs", ":domain", ":outputs", ":certified", ":fluents")
        for k in kw:
            if k not in allowed:
                raise r.fail(kw[k] if isinstance(kw[k], SList) else sec,
                             f"{what}: unknown keyword {k}; expected {', '.join(allowed)}")
        inputs = tuple(v for v, _ in r.typed_list(r.expect_list(kw.get(":inputs", SList([], sec.line)), f"{what} ':inputs (...)'"), "input", var=True))
        outputs = tuple(v for v, _ in r.typed_list(r.expect_list(kw.get(":outputs", SList([], sec.line)), f"{what} ':outputs (...)'"), "output", var=True))
        domain = _conjuncts(r, kw.get(":domain"), f"{what} :domain")
        certified = _conjuncts(r, kw.get(":certified"), f"{what} :certified")
        for v in outputs:
            if v in inputs:
                raise r.fail(kw[":outputs"], f"{what}: {v} is both an input and an output")
        for atom in domain:
            for arg in atom[1:]:
                if arg.startswith("?") and arg not in inputs:
                    raise PddlSyntaxError(file, line_of(atom, sec.line), f"{what}: :domain uses {arg}, which is not one of its :inputs")
        for atom in certified:
            for arg in atom[1:]:
                if arg.startswith("?") and arg not in inputs and arg not in outputs:
                    raise PddlSyntaxError(file, line_of(atom, sec.line),
                                          f"{what}: :certified uses {arg}, which is neither an input nor an output")
        if not certified:
            warnings.warn(f"{file}:{sec.line}: {what} certifies nothing (no :certified), so no plan can use it",
                          PddlWarning, stacklevel=2)
        fluents: tuple[str, ...] = ()
        if ":fluents" in kw:
            flist = r.expect_list(kw[":fluents"], f"{what} ':fluents (Predicate ...)'")
            fluents = tuple(str(r.expect_sym(x, "a predicate name in :fluents")) for x in flist)
        streams.append(Stream(name, inputs, domain, outputs, certified, is_rule=key == ":rule", fluents=fluents))
    return StreamFile(streams, tuple(functions))


def _external_function(r: _Reader, sec: SList) -> ExternalFunction:
    if len(sec) not in (2, 3):
        raise r.fail(sec, "expected '(:function (Name ?x ...) DOMAIN)'")
    head = r.expect_list(sec[1], "the function '(Name ?x ...)'")
    if not head or not isinstance(head[0], Sym):
        raise r.fail(head, "expected the function's name")
    params = tuple(v for v, _ in r.typed_list(head[1:], "parameter", var=True))
    domain = _conjuncts(r, sec[2], f"function {head[0]} domain") if len(sec) == 3 else ()
    for atom in domain:
        for arg in atom[1:]:
            if arg.startswith("?") and arg not in params:
                raise PddlSyntaxError(r.file, line_of(atom, sec.line), f"function {head[0]}: its domain uses {arg}, "
                                                                        "which is not one of its parameters")
    return ExternalFunction(str(head[0]), params, domain, sec.line)


def parse_streams(text: str, file: str = "stream.pddl") -> list[Stream]:
    """The streams and rules of a stream file (see :func:`parse_stream_file` for its functions too)."""
    return parse_stream_file(text, file).streams


# ----------------------------------------------------------------------------------------------------------
# problem


def parse_problem(text: str, file: str = "problem.pddl") -> Problem:
    r = _Reader(file)
    name, sections = r.define(text, "problem")
    domain_name, domain_line, objects, init, numeric = "", 0, (), [], []
    goal: Formula | None = None
    metric = None
    for sec in sections:
        key = sec[0]
        if key == ":domain":
            if len(sec) != 2:
                raise r.fail(sec, "expected '(:domain NAME)'")
            domain_name, domain_line = str(r.expect_sym(sec[1], "the domain name")), sec.line
        elif key == ":objects":
            objects = r.typed_list(sec[1:], "object", var=False)
        elif key == ":init":
            for a in sec[1:]:
                a = r.expect_list(a, "an initial fact '(Pred obj ...)'")
                if not a:
                    raise r.fail(a, "expected an initial fact, found '()'")
                if a[0] == "=":
                    numeric.append(_numeric_fact(r, a))
                    continue
                if not isinstance(a[0], Sym) or a[0] in CONNECTIVES:
                    raise r.fail(a, f"expected an initial fact '(Pred obj ...)', found {to_text(a)[:60]}")
                for arg in a[1:]:
                    if not isinstance(arg, Sym):
                        raise r.fail(arg, f"expected object names in the initial fact {to_text(a)[:60]}")
                    if arg.startswith("?"):
                        raise r.fail(arg, f"the initial fact {to_text(a)[:60]} uses the variable {arg}; name objects")
                init.append(freeze(a))
        elif key == ":goal":
            if len(sec) != 2:
                raise r.fail(sec, "expected '(:goal FORMULA)'")
            goal = freeze(sec[1])
            if isinstance(goal, str):
                raise r.fail(sec, f"expected a formula in parentheses after :goal, found {goal!r}")
        elif key == ":metric":
            metric = freeze(SList(sec[1:], sec.line))
            if tuple(metric) not in (("minimize", (TOTAL_COST,)),):
                raise r.fail(sec, f"unsupported metric {to_text(metric)}; only '(:metric minimize (total-cost))' is")
        elif key == ":requirements":
            continue
        else:
            raise r.fail(sec, f"unknown problem section {key}; expected :domain, :objects, :init, :goal or :metric")
    if not domain_line:
        raise PddlSyntaxError(file, sections[0].line if sections else 1,
                              "expected a '(:domain NAME)' section naming the domain this problem is for")
    if goal is None:
        raise PddlSyntaxError(file, name.line, "expected a '(:goal ...)' section")
    return Problem(str(name), domain_name, objects, tuple(init), goal, tuple(numeric), metric, domain_line)


def _numeric_fact(r: _Reader, a: SList) -> Formula:
    if len(a) != 3 or not isinstance(a[1], SList) or not a[1] or not isinstance(a[2], Sym) or not is_number(a[2]):
        raise r.fail(a, f"expected '(= (Function obj ...) NUMBER)', found {to_text(a)[:60]}")
    for arg in a[1]:
        if not isinstance(arg, Sym) or arg.startswith("?"):
            raise r.fail(a, f"expected object names in {to_text(a)[:60]}")
    return freeze(a)


def check_problem(dom: Domain, streams: list[Stream], prob: Problem, files: tuple[str, str, str],
                  functions: tuple[ExternalFunction, ...] = ()) -> None:
    """Cross-file checks. As in PDDLStream, a predicate that only streams or the problem use need not be
    declared in the domain: it is declared here with the arity of its first use; arities must agree."""
    dfile, sfile, pfile = files
    if prob.domain_name != dom.name:
        raise PddlSyntaxError(pfile, prob.domain_line, f"the problem is for domain {prob.domain_name!r}, but {dfile} "
                                                       f"defines {dom.name!r}; fix '(:domain ...)' or give the right domain file")

    def check(atom: Formula, file: str, what: str) -> None:
        pred = dom.predicates.get(atom[0])
        if pred is None:
            dom.predicates[atom[0]] = Predicate(atom[0], tuple((f"?x{i}", "object") for i in range(len(atom) - 1)))
            return
        if pred.arity != len(atom) - 1:
            raise PddlSyntaxError(file, line_of(atom, 1), f"{what}: {atom[0]} expects {pred.arity} arguments "
                                                          f"(as declared in {dfile}), got {len(atom) - 1}")

    for s in streams:
        for atom in (*s.domain, *s.certified):
            check(atom, sfile, "a rule" if s.is_rule else f"stream {s.name}")
        for pred in s.fluents:
            if pred not in dom.predicates:
                raise PddlSyntaxError(sfile, 1, f"stream {s.name}: :fluents names {pred!r}, which {dfile} does not "
                                                "declare; list predicates of the domain")
    for fn in functions:
        for atom in fn.domain:
            check(atom, sfile, f"function {fn.name}")
    for atom in prob.init:
        check(atom, pfile, f"the initial fact {to_text(atom)}")
    for atom in atoms_of(prob.goal):
        if atom[0] not in dom.predicates:
            raise PddlSyntaxError(pfile, line_of(atom, 1), f"the goal uses predicate {atom[0]!r}, which neither {dfile} "
                                                           "nor the streams declare")
        check(atom, pfile, "the goal")
    for atom, owner, where in _condition_atoms(dom):
        if atom[0] not in dom.predicates:
            raise PddlSyntaxError(dfile, line_of(atom, where), f"{owner} uses predicate {atom[0]!r}, which neither "
                                                               f"{dfile}'s :predicates nor the streams declare")
        check(atom, dfile, owner)
    for var, inner in _free_variables(prob.goal, frozenset()):
        raise PddlSyntaxError(pfile, line_of(inner, 1), f"the goal uses {var}, which no exists/forall binds")
    names = {o for o, _ in (*dom.constants, *prob.objects)}
    for atom in (*prob.init, *atoms_of(prob.goal), *(f[1] for f in prob.numeric)):
        for arg in atom[1:]:
            if not arg.startswith("?") and arg not in names:
                raise PddlSyntaxError(pfile, line_of(atom, 1), f"{to_text(atom)} uses {arg!r}, which is not in :objects")
    _check_functions(dom, functions, prob, files)


def _check_functions(dom: Domain, functions: tuple[ExternalFunction, ...], prob: Problem, files: tuple[str, str, str]) -> None:
    """Every function a cost uses is declared (domain ``:functions`` or a stream file's ``:function``)
    with the arity it is used with; numeric initial values name declared functions."""
    dfile, sfile, pfile = files
    arity = {n: len(p) for n, p in dom.function_params.items()}
    for fn in functions:
        if fn.name in arity and arity[fn.name] != len(fn.params):
            raise PddlSyntaxError(sfile, fn.line, f"function {fn.name} has {len(fn.params)} parameters here but "
                                                  f"{arity[fn.name]} in {dfile}")
        arity[fn.name] = len(fn.params)
    for act in dom.actions.values():
        for expr in cost_expressions(act.effect):
            for term in function_terms(expr):
                line = line_of(term, line_of(expr, 1))
                if term[0] not in arity:
                    raise PddlSyntaxError(dfile, line, f"action {act.name}: the cost uses function {term[0]!r}, which is "
                                                       f"declared neither in {dfile}'s :functions nor by a (:function ...) "
                                                       f"in {sfile}")
                if arity[term[0]] != len(term) - 1:
                    raise PddlSyntaxError(dfile, line, f"action {act.name}: {term[0]} expects {arity[term[0]]} arguments, "
                                                       f"got {len(term) - 1}")
    for fact in prob.numeric:
        term = fact[1]
        if term[0] == TOTAL_COST:
            continue
        if term[0] not in arity:
            raise PddlSyntaxError(pfile, line_of(fact, 1), f"{to_text(fact)} gives a value to {term[0]!r}, which is not "
                                                           f"a declared function; declare it in {dfile}'s :functions")
        if arity[term[0]] != len(term) - 1:
            raise PddlSyntaxError(pfile, line_of(fact, 1), f"{to_text(fact)}: {term[0]} expects {arity[term[0]]} "
                                                           f"arguments, got {len(term) - 1}")
        if float(fact[2]) < 0:
            raise PddlSyntaxError(pfile, line_of(fact, 1), f"{to_text(fact)}: action costs must be >= 0")


def read_text(path: Path) -> str:
    return read_source(path)
