"""The mutation table: faults injected into real plan files, each rejected with a message that names the
action, the time step and the objects involved. The unbroken plans are valid; the pybullet replay (the
second opinion) agrees on every plan of the table."""

from __future__ import annotations

import pytest

from domains.pybullet.replay import validate_plan as replay_in_pybullet
from services.validator import Issue, validate_plan
from tests.validator.mutation_support import MUTATIONS, Mutation, fixture

FIXTURES = ("transport3.json", "cook1.json", "regrasp.json")


@pytest.mark.parametrize("name", FIXTURES)
def test_the_real_plans_are_valid(name: str) -> None:
    report = validate_plan(fixture(name))
    assert report.ok, report.text()
    assert report.states_checked > 300 and not report.notes


def _matches(issue: Issue, m: Mutation) -> bool:
    return (
        issue.kind == m.kind
        and issue.action == m.action
        and all(any(want in obj for obj in issue.objects) for want in m.objects)
    )


def test_the_table_is_big_enough() -> None:
    assert len(MUTATIONS) >= 12 and len({m.name for m in MUTATIONS}) == len(MUTATIONS)


@pytest.mark.parametrize("m", MUTATIONS, ids=[m.name for m in MUTATIONS])
def test_mutation_is_rejected_naming_action_step_and_objects(m: Mutation) -> None:
    report = validate_plan(m.plan())
    assert not report.ok, f"{m.name}: accepted\n{report.text()}"
    found = [i for i in report.issues if _matches(i, m)]
    assert found, f"{m.name}: no {m.kind} issue at action {m.action} naming {m.objects}\n{report.text()}"
    issue = found[0]
    text = report.text()
    if m.action is not None:
        name = m.plan()["actions"][m.action]["name"]
        assert issue.step is not None and f"action {m.action} {name}, step {issue.step}:" in text
    else:
        assert issue.text().startswith("goal, after action ")
    for obj in issue.objects:
        assert obj.removeprefix("robot link ").removeprefix("held ") in issue.message or obj in (
            "the previous configuration",
            "its limit",
            "the hand",
        ), issue.text()


@pytest.mark.parametrize("name", FIXTURES)
def test_the_second_opinion_accepts_the_real_plans(name: str) -> None:
    report = replay_in_pybullet(fixture(name))
    assert report.ok, report.text()


@pytest.mark.parametrize("m", MUTATIONS, ids=[m.name for m in MUTATIONS])
def test_the_second_opinion_rejects_the_mutations_too(m: Mutation) -> None:
    assert not replay_in_pybullet(m.plan()).ok, m.name
