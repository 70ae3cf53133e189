"""Failure hints (skeletons/hints.py) and the evidence a failing test gives (search/blocking_tests.py): pure
logic, on the fill1d example's domain."""

from __future__ import annotations

from pathlib import Path

from services.planner.pddl.reader import parse_domain
from services.planner.search.blocking_tests import EVIDENCE, FailingTests, action_after
from services.planner.skeleton import ActionStep, StreamStep
from services.planner.skeletons.hints import Hint, constrained

FILL = Path(__file__).resolve().parents[2] / "examples" / "fill1d"


def test_a_blocker_standing_where_it_stood_frees_nothing():
    domain = parse_domain((FILL / "domain.pddl").read_text())
    hint = Hint("place", ((0, "r0"), (1, "a")), frozenset({frozenset({"c", "pc"})}))
    objects = {o: "object" for o in ("r0", "a", "c", "pc")}
    init = [("atpose", "c", "pc"), ("block", "c"), ("handempty", "r0")]
    guarded, _ = constrained(domain, [hint], objects, init)
    pre = str(guarded.actions["place"].precondition)
    # touching c and pc (picking c) is not enough: c must have left pc (a fluent fact of the initial state);
    # a static fact among the blockers' objects asks for nothing
    assert "('etamp-touched', 'c')" in pre and "('not', ('atpose', 'c', 'pc'))" in pre
    assert "('not', ('block', 'c'))" not in pre
    plain, _ = constrained(domain, [hint], objects)
    assert "atpose', 'c', 'pc'" not in str(plain.actions["place"].precondition)


def test_a_test_names_its_unmoved_objects_after_enough_samples():
    test = StreamStep("test-cfree", ("a", "#p1", "c", "pc"), ())
    place = ActionStep("place", ("r0", "a", "#p1", "#g1", "#q1"))
    steps = [StreamStep("sample-pose", ("a", "red"), ("#p1",)), test, place]
    assert action_after(steps, test) == place
    assert FailingTests.unmoved(test, place) == ("c", "pc")
    evidence = FailingTests()
    key = (("place", ((0, "r0"), (1, "a"))), ("c", "pc"))
    seen = [evidence.add(key, ({"name": "a"}, 7.0 + i, {"name": "c"}, 7.6)) for i in range(EVIDENCE + 2)]
    assert seen == [False] * (EVIDENCE - 1) + [True, False, False]  # once, at the EVIDENCE-th sample
    assert not evidence.add(("other", ()), (1,))  # per blocked action and objects
