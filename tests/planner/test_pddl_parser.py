"""The PDDL / PDDLStream parser: what it accepts, and errors that name the file, the line and the fix."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from services.planner.pddl import PddlSyntaxError, PddlWarning, parse_domain, parse_problem, parse_streams
from services.planner.pddl.writer import domain_text

REPO = Path(__file__).resolve().parents[2]
FIXTURES = Path(__file__).parent / "fixtures" / "kuka_style"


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
    assert set(streams) == {"sample-pose", "sample-grasp", "inverse-kinematics", "plan-free-motion", "plan-holding-motion"}
    ik = streams["inverse-kinematics"]
    assert ik.inputs == ("?b", "?p", "?g") and ik.outputs == ("?q", "?t")
    assert ("kin", "?b", "?p", "?g", "?q", "?t") in ik.certified


def test_test_stream_without_outputs():
    streams = {s.name: s for s in parse_streams((REPO / "domains/regrasp/stream.pddl").read_text())}
    assert streams["test-visible"].outputs == ()
    assert streams["test-visible"].certified == (("visible", "?b", "?p", "?c"),)


def test_fluents_and_functions_are_ignored_with_a_warning():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        streams = parse_streams((FIXTURES / "stream.pddl").read_text(), "stream.pddl")
    messages = [str(w.message) for w in caught if issubclass(w.category, PddlWarning)]
    assert any("plan-free-motion: :fluents ignored" in m and m.startswith("stream.pddl:22:") for m in messages)
    assert any(":function" in m for m in messages)
    assert "plan-free-motion" in {s.name for s in streams}


@pytest.mark.parametrize(
    ("text", "line", "expected"),
    [
        ("(define (domain d)\n  (:predicates (p))\n  (:action a :parameters () :effect (p))\n", 1, "expected ')'"),
        ("(define (domain d))\n)", 2, "unexpected ')'"),
        ("(define (problem d))", 1, "expected '(domain NAME)'"),
        ("(define (domain d)\n (:predicates (p))\n (:action a :parameters (x) :effect (p)))", 3, "expected a variable"),
        ("(define (domain d)\n (:predicates (p ?x))\n (:action a :parameters (?x) :effect (q ?x)))", 3, "undeclared predicate 'q'"),
        ("(define (domain d)\n (:predicates (p ?x))\n (:action a :parameters (?x) :effect (p)))", 3, "p expects 1 arguments"),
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
    bad = "(define (stream s)\n  (:stream f :inputs (?a)\n :domain (or (P ?a)) :outputs (?x) :certified (Q ?x)))"
    with pytest.raises(PddlSyntaxError, match="conjunction of plain atoms"):
        parse_streams(bad, "s.pddl")


def test_problem_parses_objects_init_goal_metric():
    prob = parse_problem((FIXTURES / "problem.pddl").read_text())
    assert ("celery", "object") in prob.objects
    assert ("atpose", "celery", "p-celery") in prob.init
    assert prob.goal == ("cooked", "celery")
    with pytest.raises(PddlSyntaxError, match=r"expected a '\(:goal \.\.\.\)' section"):
        parse_problem("(define (problem p) (:domain d) (:objects a) (:init))", "p.pddl")
