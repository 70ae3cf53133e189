"""The PDDL / PDDLStream parser: what it accepts, and errors that name the file, the line and the fix."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import pytest

from services.planner.pddl import PddlSyntaxError, PddlWarning, parse_domain, parse_problem, parse_streams
from services.planner.pddl.checks import check_problem
from services.planner.pddl.model import ExternalFunction
from services.planner.pddl.reader import parse_stream_file
from services.planner.pddl.sexpr import read_source
from services.planner.pddl.writer import domain_text

REPO = Path(__file__).resolve().parents[2]
FIXTURES = Path(__file__).parent / "fixtures" / "kuka_style"
RULE = Path(__file__).parent / "fixtures" / "rule"


def test_transport_domain_parses_typed_costs_derived_negation_equality():
    dom = parse_domain((REPO / "domains/transport/domain.pddl").read_text())
    assert dom.typed and dom.types["pose"] == "object"
    assert set(dom.actions) == {"move_free", "move_holding", "pick", "place"}
    # contract: parameter order is part of the interface
    assert [v for v, _ in dom.actions["pick"].params] == ["?b", "?p", "?g", "?q", "?t"]
    assert [t for _, t in dom.actions["move_holding"].params] == ["conf", "conf", "body", "grasp", "traj"]
    assert [a.name for a in dom.axioms] == ["on"]
    text = domain_text(dom)
    assert "(increase (total-cost) 1)" in text and "(not (= ?q1 ?q2))" in text


def test_stream_declarations_parse_in_contract_order():
    streams = {s.name: s for s in parse_streams((REPO / "domains/transport/stream.pddl").read_text())}
    assert set(streams) == {
        "sample-pose",
        "sample-grasp",
        "inverse-kinematics",
        "plan-free-motion",
        "plan-holding-motion",
    }
    ik = streams["inverse-kinematics"]
    assert ik.inputs == ("?b", "?p", "?g") and ik.outputs == ("?q", "?t")
    assert ("kin", "?b", "?p", "?g", "?q", "?t") in ik.certified


def test_test_stream_without_outputs():
    streams = {s.name: s for s in parse_streams((REPO / "domains/regrasp/stream.pddl").read_text())}
    assert streams["test-visible"].outputs == ()
    assert streams["test-visible"].certified == (("visible", "?b", "?p", "?c"),)


def test_fluents_functions_and_rules_are_parsed():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sfile = parse_stream_file((FIXTURES / "stream.pddl").read_text(), "stream.pddl")
    messages = [str(w.message) for w in caught if issubclass(w.category, PddlWarning)]
    assert not any(":fluents" in m for m in messages)  # used: the stream's implementation gets those facts
    streams = {s.name: s for s in sfile.streams}
    assert streams["plan-free-motion"].fluents and not streams["sample-pose"].fluents
    assert sfile.functions == (
        ExternalFunction("distance", ("?q1", "?q2"), (("conf", "?q1"), ("conf", "?q2")), 35),
    )
    rules = parse_streams((RULE / "stream.pddl").read_text())
    assert [(r.name, r.inputs, r.outputs, r.is_rule, r.is_test) for r in rules if r.is_rule] == [
        ("rule-1", ("?w", "?s"), (), True, False),
        ("rule-2", ("?w", "?s"), (), True, False),
    ]
    assert [s.name for s in rules if s.is_test] == ["test-dry"]


@pytest.mark.parametrize(
    ("text", "line", "expected"),
    [
        (
            "(define (domain d)\n  (:predicates (p))\n  (:action a :parameters () :effect (p))\n",
            1,
            "'(define' opened on line 1 is not closed",
        ),
        ("(define (domain d))\n)", 2, "unexpected ')'"),
        ("(define (problem d))", 1, "expected '(domain NAME)'"),
        (
            "(define (domain d)\n (:predicates (p))\n (:action a :parameters (x) :effect (p)))",
            3,
            "expected a variable",
        ),
        (
            "(define (domain d)\n (:predicates (p ?x))\n (:action a :parameters (?x) :effect (q ?x)))",
            3,
            "undeclared predicate 'q'",
        ),
        (
            "(define (domain d)\n (:predicates (p ?x))\n (:action a :parameters (?x) :effect (p)))",
            3,
            "p expects 1 arguments",
        ),
        ("(define (domain d)\n\n (:frobnicate))", 3, "unknown domain section :frobnicate"),
        ("", 1, "empty file"),
    ],
)
def test_domain_syntax_errors_name_file_line_and_expectation(text, line, expected):
    with pytest.raises(PddlSyntaxError) as info:
        parse_domain(text, "bad.pddl")
    assert info.value.file == "bad.pddl" and info.value.line == line
    assert expected in str(info.value) and str(info.value).startswith(f"bad.pddl:{line}:")


def test_stream_errors():
    bad = "(define (stream s)\n  (:stream f :inputs (?a) :domain (P ?b) :outputs (?x) :certified (Q ?x)))"
    with pytest.raises(PddlSyntaxError, match=r"s.pddl:2: stream f: :domain uses \?b"):
        parse_streams(bad, "s.pddl")
    bad = (
        "(define (stream s)\n  (:stream f :inputs (?a)\n"
        " :domain (or (P ?a)) :outputs (?x) :certified (Q ?x)))"
    )
    with pytest.raises(PddlSyntaxError, match="conjunction of plain atoms"):
        parse_streams(bad, "s.pddl")


def test_problem_parses_objects_init_goal_metric():
    prob = parse_problem((FIXTURES / "problem.pddl").read_text())
    assert ("celery", "object") in prob.objects
    assert ("atpose", "celery", "p-celery") in prob.init
    assert prob.goal == ("cooked", "celery")
    with pytest.raises(PddlSyntaxError, match=r"expected a '\(:goal \.\.\.\)' section"):
        parse_problem("(define (problem p) (:domain d) (:objects a) (:init))", "p.pddl")


# ---- errors at the offending line (issue 13) ----------------------------------------------------------

TWO_ACTIONS = """(define (domain d)
  (:predicates (p ?x) (q ?x))
  (:action a :parameters (?x)
    :precondition PRE
    :effect (q ?x)CLOSE
  (:action b :parameters (?x)
    :precondition (q ?x)
    :effect (p ?x))
)
"""


@pytest.mark.parametrize(
    ("pre", "close", "line", "expected"),
    [
        (
            "(p ?x)",
            "",
            3,
            "'(:action a' opened on line 3 is not closed before ':action' on line 6: a ')' is missing",
        ),
        (
            "(and (p ?x)",
            ")",
            4,
            "'(and' opened on line 4 is not closed before ':effect' on line 5: a ')' is missing",
        ),
        (
            "(p ?x))",
            ")",
            4,
            "a ')' too many: '(:action a' (opened on line 3) is closed on line 4, before ':effect' on line 5",
        ),
    ],
)
def test_unbalanced_parentheses_point_at_the_form_not_the_file_end(pre, close, line, expected):
    with pytest.raises(PddlSyntaxError) as info:
        parse_domain(TWO_ACTIONS.replace("PRE", pre).replace("CLOSE", close), "d.pddl")
    assert info.value.line == line and str(info.value) == f"d.pddl:{line}: {expected}"


def test_a_non_utf8_file_names_the_file_and_the_line(tmp_path):
    bad = tmp_path / "domain.pddl"
    bad.write_bytes(b"(define (domain d)\n  (:predicates (p))\n  ; caf\xe9\n)\n")
    with pytest.raises(
        PddlSyntaxError, match=rf"^{bad}:3: the file is not UTF-8 text: byte 0xe9 at column 8"
    ):
        read_source(bad)


def _cross(domain: str, stream: str, problem: str):
    dom = parse_domain(domain, "d.pddl")
    sfile = parse_stream_file(stream, "s.pddl")
    prob = parse_problem(problem, "p.pddl")
    check_problem(dom, sfile.streams, prob, ("d.pddl", "s.pddl", "p.pddl"), sfile.functions)


DOM = """(define (domain d)
  (:requirements :strips :action-costs)
  (:predicates (p ?x) (q ?x))
  (:functions (Cost ?x))
  (:action a :parameters (?x)
    :precondition (and (p ?x)
                       (r ?x))
    :effect (and (q ?x) (increase (total-cost) (Cost ?x)))))"""
NO_STREAMS = "(define (stream s))"
PROB = "(define (problem x)\n (:domain d)\n (:objects o)\n (:init (p o)\n  (= (Cost o) 2))\n (:goal (q o)))"


@pytest.mark.parametrize(
    ("domain", "stream", "problem", "where", "expected"),
    [
        (
            DOM,
            NO_STREAMS,
            PROB.replace("(:domain d)", "(:domain other)"),
            "p.pddl:2",
            "the problem is for domain 'other', but d.pddl defines 'd'",
        ),
        (
            DOM,
            NO_STREAMS,
            PROB,
            "d.pddl:7",
            "action a uses predicate 'r', which neither d.pddl's :predicates nor the streams",
        ),
        (
            DOM.replace("(r ?x)", "(p ?x ?x)"),
            NO_STREAMS,
            PROB,
            "d.pddl:7",
            "action a: p expects 1 arguments, got 2",
        ),
        (
            DOM.replace("(r ?x)", "(p ?y)"),
            NO_STREAMS,
            PROB,
            "d.pddl:7",
            "action a uses ?y, which is neither one of its parameters",
        ),
        (
            DOM.replace("(r ?x)", "(p ?x)").replace("(Cost ?x)))))", "(Time ?x)))))"),
            NO_STREAMS,
            PROB,
            "d.pddl:8",
            "action a: the cost uses function 'time', which is declared neither",
        ),
        (
            DOM.replace("(r ?x)", "(p ?x)"),
            NO_STREAMS,
            PROB.replace("(= (Cost o) 2)", "(= (Cots o) 2)"),
            "p.pddl:5",
            "(= (cots o) 2) gives a value to 'cots', which is not a declared function",
        ),
        (
            DOM.replace("(r ?x)", "(p ?x)"),
            NO_STREAMS,
            PROB.replace("(:goal (q o))", "(:goal (q z))"),
            "p.pddl:6",
            "(q z) uses 'z', which is not in :objects",
        ),
        (
            DOM.replace("(r ?x)", "(p ?x)"),
            "(define (stream s)\n (:stream f :inputs (?a) :domain (p ?a)\n"
            "   :outputs (?b) :certified (p ?a ?b)))",
            PROB,
            "s.pddl:3",
            "stream f: p expects 1 arguments (as declared in d.pddl), got 2",
        ),
    ],
)
def test_cross_file_errors_name_the_file_and_line(domain, stream, problem, where, expected):
    with pytest.raises(PddlSyntaxError) as info:
        _cross(domain, stream, problem)
    assert str(info.value).startswith(f"{where}: {expected}")


def test_the_cross_file_check_declares_stream_predicates_in_a_copy_of_the_domain():
    dom = parse_domain(DOM, "d.pddl")
    read = dict(dom.predicates)
    sfile = parse_stream_file(
        "(define (stream s)\n (:stream f :inputs (?a) :domain (p ?a)\n   :outputs () :certified (r ?a)))",
        "s.pddl",
    )
    checked = check_problem(
        dom, sfile.streams, parse_problem(PROB, "p.pddl"), ("d.pddl", "s.pddl", "p.pddl"), sfile.functions
    )
    assert dom.predicates == read and "r" not in dom.predicates  # the domain as it was read
    assert checked.predicates["r"].arity == 1 and checked.actions == dom.actions


@pytest.mark.parametrize(
    ("effect", "expected"),
    [
        ("(increase (total-cost) -1)", "the cost -1 is negative"),
        (
            "(when (p ?x) (increase (total-cost) 1))",
            "an action cost inside a conditional or universal effect",
        ),
        ("(increase (fuel) 1)", "only (increase (total-cost) ...) is supported"),
    ],
)
def test_unsupported_costs_are_refused_at_their_line(effect, expected):
    text = (
        f"(define (domain d)\n (:predicates (p ?x))\n (:action a :parameters (?x)\n  :effect\n   {effect}))"
    )
    with pytest.raises(PddlSyntaxError, match=rf"^bad.pddl:5: action a: .*{re.escape(expected)}"):
        parse_domain(text, "bad.pddl")


def test_problem_needs_its_domain_and_a_supported_metric():
    with pytest.raises(PddlSyntaxError, match=r"p.pddl:1: expected a '\(:domain NAME\)' section"):
        parse_problem("(define (problem p) (:objects a) (:init) (:goal (q a)))", "p.pddl")
    with pytest.raises(
        PddlSyntaxError, match=r"p.pddl:2: unsupported metric .*only '\(:metric minimize \(total-cost\)\)'"
    ):
        parse_problem(
            "(define (problem p) (:domain d) (:goal (q a))\n (:metric maximize (total-cost)))", "p.pddl"
        )


def test_arithmetic_of_costs() -> None:
    from services.planner.pddl.model import arithmetic

    assert arithmetic("+", [1.0, 2.5]) == 3.5 and arithmetic("*", [2.0, 3.0, 0.5]) == 3.0
    assert arithmetic("-", [4.0]) == -4.0 and arithmetic("-", [4.0, 1.0, 0.5]) == 2.5
    assert arithmetic("/", [3.0, 2.0]) == 1.5
    with pytest.raises(ZeroDivisionError):
        arithmetic("/", [1.0, 0.0])


def test_nesting_past_the_limit_is_a_syntax_error_naming_the_line_and_the_limit():
    from services.planner.pddl.sexpr import MAX_DEPTH

    def problem(depth: int) -> str:  # define, :goal and the atom are 3 of the levels
        goal = "(and " * (depth - 3) + "(p a)" + ")" * (depth - 3)
        return f"(define (problem p) (:domain d) (:objects a)\n (:init)\n (:goal {goal}))"

    assert parse_problem(problem(MAX_DEPTH), "p.pddl").goal[0] == "and"
    with pytest.raises(PddlSyntaxError) as info:
        parse_problem(problem(MAX_DEPTH + 1), "p.pddl")
    assert info.value.line == 3 and f"nested more than {MAX_DEPTH} deep" in str(info.value)
    assert "inside '(:goal' opened on line 3" in str(info.value)
    with pytest.raises(PddlSyntaxError, match="the limit is 64"):  # 5000 levels: no RecursionError
        parse_problem(problem(5000), "p.pddl")


def test_a_duplicate_among_many_objects_is_found():
    names = " ".join(f"o{i}" for i in range(20_000))
    prob = parse_problem(f"(define (problem p) (:domain d) (:objects {names}) (:init) (:goal (p o1)))")
    assert len(prob.objects) == 20_000
    with pytest.raises(PddlSyntaxError, match="'o7' appears twice in the object list"):
        parse_problem(f"(define (problem p) (:domain d) (:objects {names} o7) (:init) (:goal (p o1)))")
