"""The PDDL / PDDLStream reader: domain, stream and problem files into the model (:mod:`.model`), with the
file and line in every error; a domain is checked on its own as it is read (:mod:`.checks`)."""

from __future__ import annotations

import warnings
from typing import overload

from services.planner.pddl.checks import check_domain
from services.planner.pddl.model import (
    CONNECTIVES,
    TOTAL_COST,
    Action,
    Axiom,
    Domain,
    ExternalFunction,
    Formula,
    FTuple,
    PddlWarning,
    Predicate,
    Problem,
    Stream,
    StreamFile,
    TypedList,
    is_number,
)
from services.planner.pddl.sexpr import (
    PddlSyntaxError,
    SExpr,
    SList,
    Sym,
    line_of,
    parse_sexprs,
    to_text,
)


@overload
def freeze(expr: SList) -> FTuple: ...
@overload
def freeze(expr: SExpr) -> Formula | str: ...
def freeze(expr: SExpr) -> Formula | str:
    """The formula tree of an s-expression: lists become :class:`FTuple` (with their line), symbols str."""
    if isinstance(expr, list):
        out = FTuple(freeze(e) for e in expr)
        out.line = expr.line
        return out
    return str(expr)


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

    def typed_list(self, items: list[SExpr], what: str, var: bool) -> TypedList:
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
                given = items[i + 1]
                typ = "object" if isinstance(given, SList) else str(given)  # (either a b): treated as object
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
        seen: set[str] = set()  # a set, not names.count(): 20,000 objects took 6 s (quadratic)
        for n, _ in out:
            if n in seen:
                raise self.fail(items[0] if items else None, f"{n!r} appears twice in the {what} list")
            seen.add(n)
        return tuple(out)


def _keyword_args(reader: _Reader, items: list[SExpr], where: SList) -> dict[str, SExpr]:
    out: dict[str, SExpr] = {}
    i = 0
    while i < len(items):
        key = items[i]
        if not isinstance(key, Sym) or not key.startswith(":"):
            raise reader.fail(
                key if isinstance(key, Sym) else where,
                f"expected a keyword such as ':parameters', found {to_text(key)[:40]}",
            )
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
    out: list[Formula] = []
    for a in atoms:
        a = reader.expect_list(a, f"an atom in {what}")
        if not a or not isinstance(a[0], Sym) or a[0] in CONNECTIVES:
            raise reader.fail(a, f"expected a conjunction of plain atoms in {what}, found {to_text(a)[:60]}")
        for arg in a[1:]:
            if isinstance(arg, SList):
                raise reader.fail(
                    arg, f"expected object names or variables in {what}, found {to_text(arg)[:40]}"
                )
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
            body = r.expect_list(sec[2], "the derived predicate's formula in parentheses")
            dom.axioms = (
                *dom.axioms,
                Axiom(str(head[0]), r.typed_list(head[1:], "parameter", var=True), freeze(body)),
            )
        elif key == ":action":
            if len(sec) < 2 or not isinstance(sec[1], Sym):
                raise r.fail(sec, "expected an action name after ':action'")
            if str(sec[1]) in dom.actions:
                raise r.fail(sec, f"action {sec[1]} is defined twice")
            kw = _keyword_args(r, sec[2:], sec)
            for k in kw:
                if k not in (":parameters", ":precondition", ":effect"):
                    raise r.fail(
                        kw[k] if isinstance(kw[k], SList) else sec,
                        f"action {sec[1]}: unknown keyword {k}; expected :parameters, "
                        ":precondition or :effect",
                    )
            params = r.typed_list(
                r.expect_list(kw.get(":parameters", SList([], sec.line)), "':parameters (...)'"),
                "parameter",
                var=True,
            )
            parts: dict[str, Formula] = {}
            for what in ("precondition", "effect"):
                f = freeze(kw[f":{what}"]) if f":{what}" in kw else ("and",)
                if isinstance(f, str):
                    raise r.fail(
                        kw[f":{what}"],
                        f"action {sec[1]}: expected a formula in parentheses after :{what}, found {f!r}",
                    )
                parts[what] = f
            dom.actions[str(sec[1])] = Action(str(sec[1]), params, parts["precondition"], parts["effect"])
        else:
            raise r.fail(
                sec,
                f"unknown domain section {key}; expected :requirements, :types, :constants, :predicates, "
                ":functions, :derived or :action",
            )
    for ax in dom.axioms:  # derived predicates must be declared too (FD insists)
        if ax.name not in dom.predicates:
            dom.predicates[ax.name] = Predicate(ax.name, ax.params)
    check_domain(file, dom, sections)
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
            warnings.warn(
                f"{file}:{sec.line}: {key} is not used by the skeleton planner; ignored",
                PddlWarning,
                stacklevel=2,
            )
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
        allowed = (
            (":inputs", ":domain", ":certified")
            if key == ":rule"
            else (":inputs", ":domain", ":outputs", ":certified", ":fluents")
        )
        for k in kw:
            if k not in allowed:
                raise r.fail(
                    kw[k] if isinstance(kw[k], SList) else sec,
                    f"{what}: unknown keyword {k}; expected {', '.join(allowed)}",
                )
        inputs = tuple(
            v
            for v, _ in r.typed_list(
                r.expect_list(kw.get(":inputs", SList([], sec.line)), f"{what} ':inputs (...)'"),
                "input",
                var=True,
            )
        )
        outputs = tuple(
            v
            for v, _ in r.typed_list(
                r.expect_list(kw.get(":outputs", SList([], sec.line)), f"{what} ':outputs (...)'"),
                "output",
                var=True,
            )
        )
        domain = _conjuncts(r, kw.get(":domain"), f"{what} :domain")
        certified = _conjuncts(r, kw.get(":certified"), f"{what} :certified")
        for v in outputs:
            if v in inputs:
                raise r.fail(kw[":outputs"], f"{what}: {v} is both an input and an output")
        for atom in domain:
            for arg in atom[1:]:
                if arg.startswith("?") and arg not in inputs:
                    raise PddlSyntaxError(
                        file,
                        line_of(atom, sec.line),
                        f"{what}: :domain uses {arg}, which is not one of its :inputs",
                    )
        for atom in certified:
            for arg in atom[1:]:
                if arg.startswith("?") and arg not in inputs and arg not in outputs:
                    raise PddlSyntaxError(
                        file,
                        line_of(atom, sec.line),
                        f"{what}: :certified uses {arg}, which is neither an input nor an output",
                    )
        if not certified:
            warnings.warn(
                f"{file}:{sec.line}: {what} certifies nothing (no :certified), so no plan can use it",
                PddlWarning,
                stacklevel=2,
            )
        fluents: tuple[str, ...] = ()
        if ":fluents" in kw:
            flist = r.expect_list(kw[":fluents"], f"{what} ':fluents (Predicate ...)'")
            fluents = tuple(str(r.expect_sym(x, "a predicate name in :fluents")) for x in flist)
        streams.append(
            Stream(name, inputs, domain, outputs, certified, is_rule=key == ":rule", fluents=fluents)
        )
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
                raise PddlSyntaxError(
                    r.file,
                    line_of(atom, sec.line),
                    f"function {head[0]}: its domain uses {arg}, which is not one of its parameters",
                )
    return ExternalFunction(str(head[0]), params, domain, sec.line)


def parse_streams(text: str, file: str = "stream.pddl") -> list[Stream]:
    """The streams and rules of a stream file (see :func:`parse_stream_file` for its functions too)."""
    return parse_stream_file(text, file).streams


# ----------------------------------------------------------------------------------------------------------
# problem


def parse_problem(text: str, file: str = "problem.pddl") -> Problem:
    r = _Reader(file)
    name, sections = r.define(text, "problem")
    domain_name, domain_line = "", 0
    objects: TypedList = ()
    init: list[Formula] = []
    numeric: list[Formula] = []
    goal: Formula | None = None
    metric: Formula | None = None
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
                        raise r.fail(
                            arg, f"the initial fact {to_text(a)[:60]} uses the variable {arg}; name objects"
                        )
                init.append(freeze(a))
        elif key == ":goal":
            if len(sec) != 2:
                raise r.fail(sec, "expected '(:goal FORMULA)'")
            formula = freeze(sec[1])
            if isinstance(formula, str):
                raise r.fail(sec, f"expected a formula in parentheses after :goal, found {formula!r}")
            goal = formula
        elif key == ":metric":
            metric = freeze(SList(sec[1:], sec.line))
            if tuple(metric) not in (("minimize", (TOTAL_COST,)),):
                raise r.fail(
                    sec, f"unsupported metric {to_text(metric)}; only '(:metric minimize (total-cost))' is"
                )
        elif key == ":requirements":
            continue
        else:
            raise r.fail(
                sec, f"unknown problem section {key}; expected :domain, :objects, :init, :goal or :metric"
            )
    if not domain_line:
        raise PddlSyntaxError(
            file,
            sections[0].line if sections else 1,
            "expected a '(:domain NAME)' section naming the domain this problem is for",
        )
    if goal is None:
        raise PddlSyntaxError(file, name.line, "expected a '(:goal ...)' section")
    return Problem(str(name), domain_name, objects, tuple(init), goal, tuple(numeric), metric, domain_line)


def _numeric_fact(r: _Reader, a: SList) -> Formula:
    if (
        len(a) != 3
        or not isinstance(a[1], SList)
        or not a[1]
        or not isinstance(a[2], Sym)
        or not is_number(a[2])
    ):
        raise r.fail(a, f"expected '(= (Function obj ...) NUMBER)', found {to_text(a)[:60]}")
    for arg in a[1]:
        if not isinstance(arg, Sym) or arg.startswith("?"):
            raise r.fail(a, f"expected object names in {to_text(a)[:60]}")
    return freeze(a)
