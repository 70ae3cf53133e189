"""Skeletons become alternating transition/decision levels, each stream right before its first consumer."""

from __future__ import annotations

from domains.toy.skeletons import plan
from services.planner.search.segments import sink_streams, split
from services.planner.skeleton import ActionStep, Skeleton, StreamStep

DECISIONS = {"sample-pose", "sample-grasp"}


def test_levels_alternate_and_start_and_end_with_a_transition():
    segments = split(plan(("body2", "region2"), ("body1", "region2")), lambda s: s in DECISIONS)
    kinds = [s.kind for s in segments]
    assert kinds == ["transition", "decision"] * 4 + ["transition"]
    assert segments[0].steps == ()
    assert [s.steps[0].stream for s in segments if s.kind == "decision"] == [
        "sample-grasp",
        "sample-pose",
    ] * 2


def test_early_streams_sink_to_their_first_consumer_and_actions_keep_their_order():
    # The IK of body1's pick listed first (as a retracer may do) must run after body2 has been moved.
    move = plan(("body2", "region2"), ("body1", "region2"))
    ik1 = next(
        s
        for s in move.steps
        if isinstance(s, StreamStep)
        and s.stream == "inverse-kinematics"
        and s.inputs[0] == "body1"
        and s.inputs[1] == "p_body1"
    )
    grasp1 = next(s for s in move.steps if isinstance(s, StreamStep) and s.outputs == (ik1.inputs[2],))
    early = Skeleton((grasp1, ik1, *[s for s in move.steps if s not in (ik1, grasp1)]), move.cost)
    order = sink_streams(early.steps)
    assert [s for s in order if isinstance(s, ActionStep)] == list(early.actions)
    assert order.index(ik1) > order.index(
        next(s for s in order if isinstance(s, ActionStep) and s.action == "place")
    )
    produced: set[str] = set()
    for step in order:
        needed = step.inputs if isinstance(step, StreamStep) else step.args
        assert all(n in produced for n in needed if n.startswith("#")), step
        if isinstance(step, StreamStep):
            produced.update(step.outputs)
