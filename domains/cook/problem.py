"""Symbolic cook problems: N bodies on the table, every one washed on the sink and cooked on the stove."""

from __future__ import annotations

from collections.abc import Sequence

from domains.symbolic import body_names, facts_block


def problem_pddl(bodies: Sequence[str] | int = 1, *, name: str | None = None, **_geometry: object) -> str:
    """The PDDL problem for ``bodies`` (a count or names). Geometry keywords (``seed``...) are ignored."""
    bs = body_names(bodies)
    objects = [f"{b} - body" for b in bs] + [f"p_{b} - pose" for b in bs]
    objects += ["table sink stove - region", "q0 - conf"]
    init = ["(Region table)", "(Region sink)", "(Region stove)", "(Sink sink)", "(Stove stove)",
            "(Conf q0)", "(AtConf q0)", "(HandEmpty)", "(CanMove)"]
    for b in bs:
        init += [f"(Graspable {b})", f"(Pose {b} p_{b})", f"(Supported {b} p_{b} table)", f"(AtPose {b} p_{b})"]
    goal = "(and " + " ".join(f"(Cooked {b})" for b in bs) + ")"
    return facts_block(name or f"cook-{len(bs)}", "cook", objects, init, goal)
