"""Symbolic transport problems: N bodies on region1, the goal ``(On body1 region2)`` (domains/CONTRACT.md)."""

from __future__ import annotations

from collections.abc import Sequence

from domains.symbolic import body_names, facts_block


def problem_pddl(bodies: Sequence[str] | int = 1, *, name: str | None = None, **_geometry: object) -> str:
    """The PDDL problem for ``bodies`` (a count or names; the first is the target). Geometry keywords such
    as ``seed`` only shape the concrete scene, not the symbolic problem, and are accepted and ignored."""
    bs = body_names(bodies)
    objects = [f"{b} - body" for b in bs] + [f"p_{b} - pose" for b in bs]
    objects += ["region1 region2 - region", "q0 - conf"]
    init = ["(Region region1)", "(Region region2)", "(Conf q0)", "(AtConf q0)", "(HandEmpty)", "(CanMove)"]
    for b in bs:
        init += [f"(Graspable {b})", f"(Pose {b} p_{b})", f"(Supported {b} p_{b} region1)", f"(AtPose {b} p_{b})"]
    return facts_block(name or f"transport-{len(bs)}", "transport", objects, init, f"(On {bs[0]} region2)")
