"""Plans equal up to the order of independent steps are one skeleton (skeletons/equivalence.py): the pure
footprint logic on the kitchen example's domain, and the top-k stage with real planners."""

from __future__ import annotations

from pathlib import Path

from services.planner.pddl.reader import parse_domain, parse_stream_file
from services.planner.skeletons import SymbolicTask, top_k_skeletons
from services.planner.skeletons.equivalence import Footprints

KITCHEN = Path(__file__).resolve().parents[2] / "examples" / "kitchen"


def _footprints() -> Footprints:
    domain = parse_domain((KITCHEN / "domain.pddl").read_text())
    streams = parse_stream_file((KITCHEN / "stream.pddl").read_text()).streams
    return Footprints(domain, streams)


def test_what_commutes_in_the_kitchen():
    fp = _footprints()
    clean_a = ("clean", ("a", "sink"))
    # cleaning reads only where a stands (On through its axiom): the arm's moves and b's pick commute with it
    assert fp.independent(clean_a, ("move_free", ("q0", "q1", "t1")))
    assert fp.independent(clean_a, ("pick", ("b", "pb", "g", "q1", "t1")))
    assert fp.independent(clean_a, ("clean", ("b", "sink")))
    # ... picking a does not, nor does cooking a (it deletes Cleaned a)
    assert not fp.independent(clean_a, ("pick", ("a", "pa", "g", "q1", "t1")))
    assert not fp.independent(clean_a, ("cook", ("a", "stove")))
    # placing a reads where every other block stands (UnsafePose): b's pick is in its way
    assert not fp.independent(("place", ("a", "p1", "g", "q1", "t1")), ("pick", ("b", "pb", "g", "q2", "t2")))
    # a motion planned around the blocks (a :fluents stream certifies FreeMotion) depends on b's pick
    assert not fp.independent(("move_free", ("q0", "q1", "t1")), ("place", ("b", "p1", "g", "q2", "t2")))


def test_orders_of_independent_steps_are_one_skeleton():
    task = SymbolicTask.from_files(
        KITCHEN / "domain.pddl", KITCHEN / "stream.pddl", KITCHEN / "problems" / "cook2.pddl"
    )
    every = top_k_skeletons(task, k=20, planner="kstar", merge_equivalent=False)
    merged = top_k_skeletons(task, k=20, planner="kstar")
    assert every.status == merged.status == "ok"
    assert merged.stats["equivalent"] > 0
    assert merged.skeletons[0].cost == every.skeletons[0].cost

    # the 20 cheapest plans are orders of a few skeletons (where clean and cook happen between the moves
    # does not change what the search has to bind): each is, up to its order, one of the merged ones
    def steps(sk):
        return sorted(map(str, sk.actions))

    assert {tuple(steps(sk)) for sk in every.skeletons} <= {tuple(steps(sk)) for sk in merged.skeletons}
