"""regrasp: five grasp directions, chosen per pose; placements are continuous decisions."""

from __future__ import annotations

from typing import Any, ClassVar

from domains.grasps import GRASP_DIRECTIONS, grasp
from domains.transport.model import PickPlaceModel
from services.planner.domain_model import DecisionKind


class RegraspModel(PickPlaceModel):
    DECISIONS: ClassVar[dict[str, DecisionKind]] = {
        "sample-place": "continuous",
        "sample-grasp-direction": "discrete",
    }

    def grasps(self, body: str) -> list[dict[str, Any]]:
        return [grasp(self._sizes[body], d) for d in GRASP_DIRECTIONS]
