"""What the PDDL reader checks beyond the syntax: a domain on its own (declared predicates and arities, bound
variables, supported costs) and a problem with its domain and streams (:func:`check_problem`), each error
at its file and line."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

from services.planner.pddl.model import (
    ARITHMETIC,
    NUMERIC_EFFECTS,
    TOTAL_COST,
    Domain,
    ExternalFunction,
    Formula,
    Predicate,
    Problem,
    Stream,
    atoms_of,
    cost_effects,
    cost_expressions,
    free_variables,
    function_terms,
    is_number,
    is_total_cost,
)
from services.planner.pddl.sexpr import PddlSyntaxError, SList, line_of, to_text


def _check_atom(file: str, dom: Domain, atom: Formula, owner: str, where: int, declared: bool = True) -> None:
    """Arguments are names, the arity is the declared one; ``declared``: the predicate must be declared
    already (effects; conditions may use predicates only the stream file certifies, checked later)."""
    line = line_of(atom, where)
    if any(not isinstance(a, str) for a in atom[1:]):
        raise PddlSyntaxError(
            file, line, f"{owner}: expected object names or variables in {to_text(atom)[:60]}"
        )
    pred = dom.predicates.get(atom[0])
    if pred is None:
        if declared:
            raise PddlSyntaxError(
                file, line, f"{owner} uses undeclared predicate {atom[0]!r}; declare it in :predicates"
            )
        return
    if pred.arity != len(atom) - 1:
        raise PddlSyntaxError(
            file, line, f"{owner}: {atom[0]} expects {pred.arity} arguments, got {len(atom) - 1}"
        )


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


def check_domain(file: str, dom: Domain, sections: list[SList]) -> None:
    """A parsed domain's own checks: atoms against their declarations, variables bound, costs supported."""
    lines = {str(s[1]): s.line for s in sections if s[0] == ":action" and len(s) > 1}
    for atom, owner, where in _condition_atoms(dom):
        _check_atom(file, dom, atom, owner, where, declared=False)
    for act in dom.actions.values():
        owner, where = f"action {act.name}", lines.get(act.name, 1)
        params = frozenset(v for v, _ in act.params)
        for atom in _effect_atoms(act.effect):
            _check_atom(file, dom, atom, owner, where)
        _check_cost_placement(file, act.effect, owner, where, top=True)
        for f in (act.precondition, act.effect):
            for var, inner in free_variables(f, params):
                raise PddlSyntaxError(
                    file,
                    line_of(inner, where),
                    f"{owner} uses {var}, which is neither one of its parameters nor bound by exists/forall",
                )
        for inc in cost_effects(act.effect):
            _check_cost(file, inc[2], owner, line_of(inc[2], line_of(inc, where)))
    for ax in dom.axioms:
        for var, inner in free_variables(ax.body, frozenset(v for v, _ in ax.params)):
            raise PddlSyntaxError(
                file,
                line_of(inner, 1),
                f"derived predicate {ax.name} uses {var}, which is "
                "neither one of its parameters nor bound by exists/forall",
            )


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
        if head != "increase" or not is_total_cost(eff[1]):
            raise PddlSyntaxError(
                file,
                line,
                f"{owner}: {to_text(eff)[:60]}: only (increase (total-cost) ...) is "
                "supported among numeric effects",
            )
        if not top:
            raise PddlSyntaxError(
                file,
                line,
                f"{owner}: an action cost inside a conditional or universal effect is "
                "not supported; give the cost at the top of the effect",
            )


def _check_cost(file: str, expr: Formula | str, owner: str, line: int) -> None:
    if isinstance(expr, str):
        if not is_number(expr):
            raise PddlSyntaxError(
                file, line, f"{owner}: the cost {expr!r} is neither a number nor a function term"
            )
        if float(expr) < 0:
            raise PddlSyntaxError(
                file, line, f"{owner}: the cost {expr} is negative; action costs must be >= 0"
            )
        return
    if expr and expr[0] in ARITHMETIC:
        if len(expr) < 3 and expr[0] != "-":
            raise PddlSyntaxError(
                file, line, f"{owner}: ({expr[0]} ...) needs two operands in {to_text(expr)}"
            )
        for e in expr[1:]:
            _check_cost(file, e, owner, line_of(e, line))
        return
    for arg in expr[1:]:
        if not isinstance(arg, str):
            raise PddlSyntaxError(
                file, line, f"{owner}: nested terms are not supported in the cost {to_text(expr)}"
            )


def check_problem(
    dom: Domain,
    streams: list[Stream],
    prob: Problem,
    files: tuple[str, str, str],
    functions: tuple[ExternalFunction, ...] = (),
) -> Domain:
    """Cross-file checks; returns ``dom`` with the predicates only the streams and the problem use declared
    (a copy: ``dom`` itself is left as it was read). As in PDDLStream, such a predicate need not be declared
    in the domain: it is declared with the arity of its first use; arities must agree."""
    dfile, sfile, pfile = files
    if prob.domain_name != dom.name:
        raise PddlSyntaxError(
            pfile,
            prob.domain_line,
            f"the problem is for domain {prob.domain_name!r}, but {dfile} "
            f"defines {dom.name!r}; fix '(:domain ...)' or give the right domain file",
        )
    predicates = dict(dom.predicates)

    def check(atom: Formula, file: str, what: str) -> None:
        pred = predicates.get(atom[0])
        if pred is None:
            predicates[atom[0]] = Predicate(
                atom[0], tuple((f"?x{i}", "object") for i in range(len(atom) - 1))
            )
            return
        if pred.arity != len(atom) - 1:
            raise PddlSyntaxError(
                file,
                line_of(atom, 1),
                f"{what}: {atom[0]} expects {pred.arity} arguments "
                f"(as declared in {dfile}), got {len(atom) - 1}",
            )

    for s in streams:
        for atom in (*s.domain, *s.certified):
            check(atom, sfile, "a rule" if s.is_rule else f"stream {s.name}")
        for pred in s.fluents:
            if pred not in predicates:
                raise PddlSyntaxError(
                    sfile,
                    1,
                    f"stream {s.name}: :fluents names {pred!r}, which {dfile} does not "
                    "declare; list predicates of the domain",
                )
    for fn in functions:
        for atom in fn.domain:
            check(atom, sfile, f"function {fn.name}")
    for atom in prob.init:
        check(atom, pfile, f"the initial fact {to_text(atom)}")
    for atom in atoms_of(prob.goal):
        if atom[0] not in predicates:
            raise PddlSyntaxError(
                pfile,
                line_of(atom, 1),
                f"the goal uses predicate {atom[0]!r}, which neither {dfile} nor the streams declare",
            )
        check(atom, pfile, "the goal")
    for atom, owner, where in _condition_atoms(dom):
        if atom[0] not in predicates:
            raise PddlSyntaxError(
                dfile,
                line_of(atom, where),
                f"{owner} uses predicate {atom[0]!r}, which neither "
                f"{dfile}'s :predicates nor the streams declare",
            )
        check(atom, dfile, owner)
    for var, inner in free_variables(prob.goal, frozenset()):
        raise PddlSyntaxError(pfile, line_of(inner, 1), f"the goal uses {var}, which no exists/forall binds")
    names = {o for o, _ in (*dom.constants, *prob.objects)}
    for atom in (*prob.init, *atoms_of(prob.goal), *(f[1] for f in prob.numeric)):
        for arg in atom[1:]:
            if not arg.startswith("?") and arg not in names:
                raise PddlSyntaxError(
                    pfile, line_of(atom, 1), f"{to_text(atom)} uses {arg!r}, which is not in :objects"
                )
    _check_functions(dom, functions, prob, files)
    return replace(dom, predicates=predicates)


def _check_functions(
    dom: Domain, functions: tuple[ExternalFunction, ...], prob: Problem, files: tuple[str, str, str]
) -> None:
    """Every function a cost uses is declared (domain ``:functions`` or a stream file's ``:function``)
    with the arity it is used with; numeric initial values name declared functions."""
    dfile, sfile, pfile = files
    arity = {n: len(p) for n, p in dom.function_params.items()}
    for fn in functions:
        if fn.name in arity and arity[fn.name] != len(fn.params):
            raise PddlSyntaxError(
                sfile,
                fn.line,
                f"function {fn.name} has {len(fn.params)} parameters here but {arity[fn.name]} in {dfile}",
            )
        arity[fn.name] = len(fn.params)
    for act in dom.actions.values():
        for expr in cost_expressions(act.effect):
            for term in function_terms(expr):
                line = line_of(term, line_of(expr, 1))
                if term[0] not in arity:
                    raise PddlSyntaxError(
                        dfile,
                        line,
                        f"action {act.name}: the cost uses function {term[0]!r}, which is "
                        f"declared neither in {dfile}'s :functions nor by a (:function ...) "
                        f"in {sfile}",
                    )
                if arity[term[0]] != len(term) - 1:
                    raise PddlSyntaxError(
                        dfile,
                        line,
                        f"action {act.name}: {term[0]} expects {arity[term[0]]} arguments, "
                        f"got {len(term) - 1}",
                    )
    for fact in prob.numeric:
        term = fact[1]
        if term[0] == TOTAL_COST:
            continue
        if term[0] not in arity:
            raise PddlSyntaxError(
                pfile,
                line_of(fact, 1),
                f"{to_text(fact)} gives a value to {term[0]!r}, which is not "
                f"a declared function; declare it in {dfile}'s :functions",
            )
        if arity[term[0]] != len(term) - 1:
            raise PddlSyntaxError(
                pfile,
                line_of(fact, 1),
                f"{to_text(fact)}: {term[0]} expects {arity[term[0]]} arguments, got {len(term) - 1}",
            )
        if float(fact[2]) < 0:
            raise PddlSyntaxError(pfile, line_of(fact, 1), f"{to_text(fact)}: action costs must be >= 0")
