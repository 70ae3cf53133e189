"""Failure hints (skeletons/hints.py) and the evidence a failing test gives (search/blocking_tests.py): pure
logic, on the fill1d example's domain."""

from __future__ import annotations

from pathlib import Path

from services.planner.pddl.reader import parse_domain
from services.planner.pddl.writer import GOAL_REACHED, stop_at_goal
from services.planner.search.blocking_tests import EVIDENCE, FailingTests, action_after
from services.planner.skeleton import ActionStep, StreamStep
from services.planner.skeletons.hints import FREED, Hint, constrained, weak_goal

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


def test_a_weak_hint_asks_for_its_last_step_freed_before_the_goal():
    domain = parse_domain((FILL / "domain.pddl").read_text())
    objects = {o: "object" for o in ("r0", "a", "b", "c", "pc", "red")}
    guarded, _ = stop_at_goal(domain, ("in", "a", "red"), objects)
    newest = Hint("place", ((0, "r0"), (1, "c")), frozenset({frozenset({"a"})}))
    older = Hint("place", ((0, "r0"), (1, "a")), frozenset({frozenset({"c", "pc"})}))
    init = [("atpose", "c", "pc"), ("handempty", "r0")]
    weak, _ = constrained(guarded, [newest], objects, init, weak=[older])
    flag = f"{FREED}-0"
    assert weak_goal([older]) == ("and", (flag,))
    # the newest is obeyed as before: its step waits for a
    assert "('etamp-touched', 'a')" in str(weak.actions["place"].precondition)
    # the older one: placing a with c gone from pc sets the flag, placing a otherwise clears it; placing
    # another body leaves it alone
    effect = weak.actions["place"].effect
    when = [e for e in effect[1:] if isinstance(e, tuple) and e[0] == "when"]
    assert [w[2] for w in when] == [(flag,), ("not", (flag,))]
    for w in when:
        assert ("=", "?b", "a") in w[1][1:] and "('not', ('atpose', 'c', 'pc'))" in str(w[1])
    # the goal holds (for the guard and for our grounder) only with the flag
    goal_axiom = next(ax for ax in weak.axioms if ax.name == GOAL_REACHED)
    assert goal_axiom.body[-1] == ("and", (flag,))
    assert weak.predicates[flag].params == ()
    strict, _ = constrained(guarded, [newest, older], objects, init)
    assert "etamp-freed" not in str(strict.actions["place"].effect)
