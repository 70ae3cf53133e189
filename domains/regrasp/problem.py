"""Symbolic regrasp problems: body1 in the drawer, the goal ``(On body1 shelf)``, a fixed camera."""

from __future__ import annotations

from collections.abc import Sequence

from domains.symbolic import body_names, facts_block


def problem_pddl(bodies: Sequence[str] | int = 1, *, name: str | None = None, **_geometry: object) -> str:
    """The PDDL problem; every body starts in the drawer, body1 is the target.
    Geometry keywords are ignored."""
    bs = body_names(bodies)
    objects = [f"{b} - body" for b in bs] + [f"p_{b} - pose" for b in bs]
    objects += ["drawer table shelf - region", "q0 - conf", "camera - camera"]
    init = [
        "(Region drawer)",
        "(Region table)",
        "(Region shelf)",
        "(Camera camera)",
        "(Conf q0)",
        "(AtConf q0)",
        "(HandEmpty)",
        "(CanMove)",
    ]
    for b in bs:
        init += [
            f"(Graspable {b})",
            f"(Pose {b} p_{b})",
            f"(Supported {b} p_{b} drawer)",
            f"(AtPose {b} p_{b})",
        ]
    return facts_block(name or f"regrasp-{len(bs)}", "regrasp", objects, init, f"(On {bs[0]} shelf)")
