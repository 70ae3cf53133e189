"""Hand-written toy skeletons (what the skeleton stage retraces from the top-k action plans of Table III).

``transfer(body, pose, region, conf, tag)`` is one pick-and-place in the contract's transport vocabulary;
``plan(*moves)`` chains transfers into a skeleton whose cost is its number of actions. Used by the
search tests and ``etamp bench recording`` (a toy search without the skeleton stage).
"""

from __future__ import annotations

from services.planner.skeleton import ActionStep, Skeleton, Step, StreamStep


def transfer(body: str, pose: str, region: str, conf: str, tag: str) -> tuple[list[Step], str, str]:
    """Steps moving ``body`` from ``pose`` onto ``region`` with the hand at ``conf``; returns
    (steps, new pose symbol, new conf symbol)."""
    g, q1, t1, t2, p, q2, t3, t4 = (f"#{n}{tag}" for n in ("g", "q", "ta", "tf", "p", "q", "tb", "th"))
    q2 = f"#q{tag}b"
    steps: list[Step] = [
        StreamStep("sample-grasp", (body,), (g,)),
        StreamStep("inverse-kinematics", (body, pose, g), (q1, t1)),
        StreamStep("plan-free-motion", (conf, q1), (t2,)),
        ActionStep("move_free", (conf, q1, t2)),
        ActionStep("pick", (body, pose, g, q1, t1)),
        StreamStep("sample-pose", (body, region), (p,)),
        StreamStep("inverse-kinematics", (body, p, g), (q2, t3)),
        StreamStep("plan-holding-motion", (q1, q2, body, g), (t4,)),
        ActionStep("move_holding", (q1, q2, body, g, t4)),
        ActionStep("place", (body, p, g, q2, t3)),
    ]
    return steps, p, q2


def plan(*moves: tuple[str, str], index: int = 0) -> Skeleton:
    """A skeleton for the moves ``(body, region)`` in order, from the initial state."""
    steps: list[Step] = []
    poses: dict[str, str] = {}
    conf = "q0"
    for i, (body, region) in enumerate(moves):
        s, poses[body], conf = transfer(body, poses.get(body, f"p_{body}"), region, conf, f"{i}")
        steps += s
    return Skeleton(tuple(steps), float(sum(isinstance(s, ActionStep) for s in steps)), index)


def two_body_skeletons() -> list[Skeleton]:
    """Table III's plans for the 2-body task, cheapest first (plan1 is infeasible: body2 blocks body1)."""
    moves = [
        [("body1", "region2")],
        [("body1", "region1"), ("body1", "region2")],
        [("body1", "region2"), ("body2", "region2")],
        [("body2", "region1"), ("body1", "region2")],
        [("body2", "region2"), ("body1", "region2")],
    ]
    return [plan(*m, index=i) for i, m in enumerate(moves)]
