"""cook: clean every body on the sink, then cook it on the stove, with a Panda on a planar base (a built-in
family; a domain package like domains/transport, with :class:`domains.cook.model.CookModel`)."""

from __future__ import annotations

from typing import Any

from domains.pybullet.package import CONTEXT, close_world, lazy_streams, make_world, validate

DOMAIN_PDDL = "domain.pddl"
STREAM_PDDL = "stream.pddl"
DECISIONS = {"sample-pose": "continuous", "sample-grasp": "discrete"}
STREAM_NAMES = (
    "sample-pose",
    "sample-grasp",
    "inverse-kinematics",
    "plan-base-motion",
    "plan-holding-base-motion",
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
    from domains.cook.model import CookModel

    return CookModel(values["scene"])


__getattr__ = lazy_streams(STREAM_NAMES)
