"""``assert_valid(plan)``: every plan the test suite produces goes through the independent validator."""

from __future__ import annotations

from typing import Any

from services.validator import Report, validate_plan


def assert_valid(plan: Any) -> Report:
    """The validator's report on ``plan`` (a plan file dict or PlanFile); fails the test if it rejects it."""
    report = validate_plan(plan)
    assert report.ok, f"the independent validator rejects the plan:\n{report.text()}"
    return report
