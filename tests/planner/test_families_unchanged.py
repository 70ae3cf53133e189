"""The built-in families' skeletons after issue 13 (PDDLStream semantics): the same counts and costs as
before it (tests/planner/fixtures/families_before_issue13.json, written by the code of commit 0f361f1 with
k=50). Which of several equal-cost skeletons fill the last places can differ between runs of either
version (the planners' tie order depends on hash seeds), so the steps are not compared. Since issue 27,
plans equal up to the order of independent steps are one skeleton (cook's clean and cook actions commute
with the arm's moves); the record counts every order, so it is compared with that merging off, and with
it on each family keeps its cheapest cost and no more skeletons than before."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from domains.symbolic import symbolic_task
from services.planner.skeletons import top_k_skeletons

BEFORE = json.loads((Path(__file__).parent / "fixtures" / "families_before_issue13.json").read_text())

# SymK's proof that no more than the skeletons found exist sometimes does not end before the time limit,
# with the code before issue 13 as after it (regrasp 1 run in 6 here, transport-1 once in a loaded full
# suite), so SymK is asked for exactly as many as exist and K* (whose proof ends) checks the count of the
# rows with fewer than 50; the "kstar transport 1" row is compared with SymK's record (the same skeletons)
ROWS = [
    "symk transport 1",
    "symk transport 2",
    "symk transport 3",
    "symk cook 1",
    "symk cook 2",
    "kstar transport 1",
    "kstar transport 2",
    "kstar cook 2",
    "kstar regrasp 1",
]
K = 50


@pytest.mark.parametrize("row", ROWS)
def test_counts_and_costs_as_before(row):
    planner, family, bodies = row.split()
    before = BEFORE.get(row) or BEFORE[f"symk {family} {bodies}"]
    k = min(K, before["count"]) if planner == "symk" else K
    result = top_k_skeletons(symbolic_task(family, int(bodies)), k=k, planner=planner, merge_equivalent=False)
    assert result.status == before["status"]
    assert [sk.cost for sk in result.skeletons] == before["costs"]
    assert len(result.skeletons) == before["count"]


@pytest.mark.parametrize("row", ["kstar transport 2", "kstar cook 2"])
def test_merging_equivalent_plans_keeps_the_cheapest(row):
    planner, family, bodies = row.split()
    before = BEFORE.get(row) or BEFORE[f"symk {family} {bodies}"]
    result = top_k_skeletons(symbolic_task(family, int(bodies)), k=K, planner=planner)
    assert result.status == before["status"]
    assert result.skeletons[0].cost == before["costs"][0]
    assert len(result.skeletons) <= before["count"]
