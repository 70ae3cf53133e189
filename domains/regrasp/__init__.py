"""regrasp: take a cuboid out of a drawer and stand it on a shelf, regrasping it on the table when the grasp
that reaches into the drawer cannot place it (a built-in family; a domain package like domains/transport,
with :class:`domains.regrasp.model.RegraspModel`)."""

from __future__ import annotations

from typing import Any

from domains.pybullet.package import CONTEXT, close_world, lazy_streams, make_world, validate

DOMAIN_PDDL = "domain.pddl"
STREAM_PDDL = "stream.pddl"
DECISIONS = {"sample-place": "continuous", "sample-grasp-direction": "discrete"}
STREAM_NAMES = (
    "sample-grasp-direction",
    "sample-place",
    "inverse-kinematics",
    "plan-free-motion",
    "plan-holding-motion",
    "test-visible",
)
__all__ = [
    "CONTEXT",
    "DECISIONS",
    "DOMAIN_PDDL",
    "STREAM_PDDL",
    "close_world",
    "make_world",
    "state_model",
    "validate",
]


def state_model(values: dict[str, Any], task: Any = None) -> Any:
    from domains.regrasp.model import RegraspModel

    return RegraspModel(values["scene"])


__getattr__ = lazy_streams(STREAM_NAMES)
