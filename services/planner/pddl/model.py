"""The PDDL / PDDLStream model: domains, stream declarations, problems, and their parsers.

Formulas stay as trees of lower-cased strings (``("and", ("AtPose", "?b", "?p"), ("not", ...))``), which
is what both the grounding code and the PDDL writer want. Supported: ``:typing``, ``:equality``,
``:negative-preconditions``, ``:disjunctive-preconditions``, quantifiers, ``:derived-predicates``,
conditional effects and ``:action-costs`` (``increase (total-cost) N``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

from services.planner.pddl.sexpr import PddlSyntaxError, SExpr, SList, Sym, line_of, parse_sexprs, to_text

Formula = tuple  # nested tuples of str
TypedList = tuple[tuple[str, str], ...]  # ((name, type), ...)


class PddlWarning(UserWarning):
    """A construct that is accepted but ignored (e.g. a stream's ``:fluents``)."""


def freeze(expr: SExpr) -> Formula | str:
    if isinstance(expr, list):
        return tuple(freeze(e) for e in expr)
    return str(expr)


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
    functions: tuple[Formula, ...] = ()
    axioms: tuple[Axiom, ...] = ()
    actions: dict[str, Action] = field(default_factory=dict)

    @property
    def typed(self) -> bool:
        return bool(self.types)

    @property
    def derived(self) -> set[str]:
        return {a.name for a in self.axioms}


@dataclass(frozen=True)
class Stream:
    """``(:stream name :inputs (...) :domain F :outputs (...) :certified F)`` (PDDLStream)."""

    name: str
    inputs: tuple[str, ...]
    domain: tuple[Formula, ...]  # conjunction of atoms over the inputs
    outputs: tuple[str, ...]
    certified: tuple[Formula, ...]  # conjunction of atoms over inputs and outputs


@dataclass
class Problem:
    name: str
    domain_name: str
    objects: TypedList
    init: tuple[Formula, ...]  # atoms; numeric ``(= (f ...) v)`` entries are kept apart in ``numeric``
    goal: Formula
    numeric: tuple[Formula, ...] = ()
    metric: Formula | None = None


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

    def define(self, text: str, kind: str) -> tuple[str, list[SList]]:
        exprs = parse_sexprs(text, self.file)
        if not exprs:
            raise PddlSyntaxError(self.file, 1, f"expected '(define ({kind} NAME) ...)', found an empty file")
        if len(exprs) > 1:
            raise self.fail(exprs[1], "expected end of file after the '(define ...)' form")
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
        return str(head[1]), sections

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
            pending.append(str(tok))
            i += 1
        out.extend((p, "object") for p in pending)
        return tuple(out)


def _keyword_args(reader: _Reader, items: list, where: SList) -> dict[str, SExpr]:
    out: dict[str, SExpr] = {}
    i = 0
    while i < len(items):
        key = items[i]
        if not isinstance(key, Sym) or not key.startswith(":"):
            raise reader.fail(key if isinstance(key, Sym) else where, f"expected a keyword such as ':parameters', found {to_text(key)[:40]}")
        if i + 1 >= len(items):
            raise reader.fail(key, f"expected a value after {key}")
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
        if not a or not isinstance(a[0], Sym) or a[0] in ("not", "or", "exists", "forall", "when", "imply"):
            raise reader.fail(a, f"expected a conjunction of plain atoms in {what}, found {to_text(a)[:60]}")
        out.append(freeze(a))
    return tuple(out)


# ----------------------------------------------------------------------------------------------------------
# domain


def parse_domain(text: str, file: str = "domain.pddl") -> Domain:
    r = _Reader(file)
    name, sections = r.define(text, "domain")
    dom = Domain(name)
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
        elif key == ":derived":
            if len(sec) != 3:
                raise r.fail(sec, "expected '(:derived (Name ?x ...) FORMULA)'")
            head = r.expect_list(sec[1], "the derived predicate '(Name ?x ...)'")
            dom.axioms = (*dom.axioms, Axiom(str(head[0]), r.typed_list(head[1:], "parameter", var=True), freeze(sec[2])))
        elif key == ":action":
            if len(sec) < 2 or not isinstance(sec[1], Sym):
                raise r.fail(sec, "expected an action name after ':action'")
            kw = _keyword_args(r, sec[2:], sec)
            params = r.typed_list(r.expect_list(kw.get(":parameters", SList([], sec.line)), "':parameters (...)'"), "parameter", var=True)
            pre = freeze(kw[":precondition"]) if ":precondition" in kw else ("and",)
            eff = freeze(kw[":effect"]) if ":effect" in kw else ("and",)
            dom.actions[str(sec[1])] = Action(str(sec[1]), params, pre, eff)
        else:
            raise r.fail(sec, f"unknown domain section {key}; expected :requirements, :types, :constants, :predicates, :functions, :derived or :action")
    for ax in dom.axioms:  # derived predicates must be declared too (FD insists)
        if ax.name not in dom.predicates:
            dom.predicates[ax.name] = Predicate(ax.name, ax.params)
    _check_domain(r, dom, sections)
    return dom


def _atoms(formula: Formula | str, bound: frozenset[str] = frozenset()):
    """Yield every atom of a formula (skipping equality and numeric effects)."""
    if not isinstance(formula, tuple) or not formula:
        return
    head = formula[0]
    if head in ("and", "or", "not", "imply"):
        for f in formula[1:]:
            yield from _atoms(f)
    elif head in ("exists", "forall"):
        yield from _atoms(formula[2])
    elif head == "when":
        yield from _atoms(formula[1])
        yield from _atoms(formula[2])
    elif head in ("increase", "decrease", "assign", "=", "scale-up", "scale-down"):
        return
    else:
        yield formula


def _check_domain(r: _Reader, dom: Domain, sections: list[SList]) -> None:
    lines = {str(s[1]): s.line for s in sections if s[0] == ":action" and len(s) > 1}
    for act in dom.actions.values():
        for f in (act.precondition, act.effect):
            for atom in _atoms(f):
                pred = dom.predicates.get(atom[0])
                where = lines.get(act.name, 1)
                if pred is None:
                    raise PddlSyntaxError(r.file, where, f"action {act.name} uses undeclared predicate {atom[0]!r}; declare it in :predicates")
                if pred.arity != len(atom) - 1:
                    raise PddlSyntaxError(r.file, where, f"action {act.name}: {atom[0]} expects {pred.arity} arguments, got {len(atom) - 1}")


# ----------------------------------------------------------------------------------------------------------
# streams


def parse_streams(text: str, file: str = "stream.pddl") -> list[Stream]:
    r = _Reader(file)
    _name, sections = r.define(text, "stream")
    streams: list[Stream] = []
    for sec in sections:
        key = sec[0]
        if key != ":stream":
            if key in (":function", ":predicate", ":rule", ":optimizer", ":wild-stream"):
                warnings.warn(f"{file}:{sec.line}: {key} is not used by the skeleton planner; ignored", PddlWarning, stacklevel=2)
                continue
            raise r.fail(sec, f"unknown stream section {key}; expected ':stream'")
        if len(sec) < 2 or not isinstance(sec[1], Sym):
            raise r.fail(sec, "expected a stream name after ':stream'")
        name = str(sec[1])
        kw = _keyword_args(r, sec[2:], sec)
        for k in kw:
            if k == ":fluents":
                warnings.warn(f"{file}:{kw[k].line if hasattr(kw[k], 'line') else sec.line}: stream {name}: :fluents ignored "
                              "(the optimistic expansion treats the stream as fluent-free)", PddlWarning, stacklevel=2)
            elif k not in (":inputs", ":domain", ":outputs", ":certified"):
                raise r.fail(sec, f"stream {name}: unknown keyword {k}; expected :inputs, :domain, :outputs, :certified or :fluents")
        inputs = tuple(v for v, _ in r.typed_list(r.expect_list(kw.get(":inputs", SList([], sec.line)), f"stream {name} ':inputs (...)'"), "input", var=True))
        outputs = tuple(v for v, _ in r.typed_list(r.expect_list(kw.get(":outputs", SList([], sec.line)), f"stream {name} ':outputs (...)'"), "output", var=True))
        domain = _conjuncts(r, kw.get(":domain"), f"stream {name} :domain")
        certified = _conjuncts(r, kw.get(":certified"), f"stream {name} :certified")
        for atom in domain:
            for arg in atom[1:]:
                if arg.startswith("?") and arg not in inputs:
                    raise r.fail(sec, f"stream {name}: :domain uses {arg}, which is not one of its :inputs")
        for atom in certified:
            for arg in atom[1:]:
                if arg.startswith("?") and arg not in inputs and arg not in outputs:
                    raise r.fail(sec, f"stream {name}: :certified uses {arg}, which is neither an input nor an output")
        streams.append(Stream(name, inputs, domain, outputs, certified))
    return streams


# ----------------------------------------------------------------------------------------------------------
# problem


def parse_problem(text: str, file: str = "problem.pddl") -> Problem:
    r = _Reader(file)
    name, sections = r.define(text, "problem")
    domain_name, objects, init, numeric = "", (), [], []
    goal: Formula | None = None
    metric = None
    for sec in sections:
        key = sec[0]
        if key == ":domain":
            domain_name = str(r.expect_sym(sec[1], "the domain name")) if len(sec) > 1 else ""
        elif key == ":objects":
            objects = r.typed_list(sec[1:], "object", var=False)
        elif key == ":init":
            for a in sec[1:]:
                a = r.expect_list(a, "an initial fact '(Pred obj ...)'")
                if not a:
                    raise r.fail(a, "expected an initial fact, found '()'")
                (numeric if a[0] == "=" else init).append(freeze(a))
        elif key == ":goal":
            if len(sec) != 2:
                raise r.fail(sec, "expected '(:goal FORMULA)'")
            goal = freeze(sec[1])
        elif key == ":metric":
            metric = freeze(SList(sec[1:], sec.line))
        elif key == ":requirements":
            continue
        else:
            raise r.fail(sec, f"unknown problem section {key}; expected :domain, :objects, :init, :goal or :metric")
    if goal is None:
        raise PddlSyntaxError(file, 1, "expected a '(:goal ...)' section")
    return Problem(name, domain_name, objects, tuple(init), goal, tuple(numeric), metric)


def check_problem(dom: Domain, streams: list[Stream], prob: Problem, files: tuple[str, str, str]) -> None:
    """Cross-file checks: every predicate a stream or the problem uses is declared with the right arity."""
    dfile, sfile, pfile = files

    def check(atom: Formula, file: str, what: str) -> None:
        pred = dom.predicates.get(atom[0])
        if pred is None:
            raise PddlSyntaxError(file, 1, f"{what} uses predicate {atom[0]!r}, which {dfile} does not declare in :predicates")
        if pred.arity != len(atom) - 1:
            raise PddlSyntaxError(file, 1, f"{what}: {atom[0]} expects {pred.arity} arguments, got {len(atom) - 1}")

    for s in streams:
        for atom in (*s.domain, *s.certified):
            check(atom, sfile, f"stream {s.name}")
    for atom in prob.init:
        check(atom, pfile, "the initial state")
    for atom in _atoms(prob.goal):
        check(atom, pfile, "the goal")
    names = {o for o, _ in (*dom.constants, *prob.objects)}
    for atom in prob.init:
        for arg in atom[1:]:
            if arg not in names:
                raise PddlSyntaxError(pfile, 1, f"the initial fact {to_text(atom)} uses {arg!r}, which is not in :objects")


def read_text(path: Path) -> str:
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise PddlSyntaxError(str(path), 0, f"cannot read the file: {exc.strerror}") from None
