"""transport: move the short body1 onto region2 while taller bodies stand in the way (a built-in family).

A domain package (domains/package.py) whose streams are the pybullet library's (domains/pybullet) and whose
state model is :class:`domains.transport.model.TransportModel`; its values carry the scene (``scene``).
"""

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
    "plan-free-motion",
    "plan-holding-motion",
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
    from domains.transport.model import TransportModel

    return TransportModel(values["scene"])


__getattr__ = lazy_streams(STREAM_NAMES)
