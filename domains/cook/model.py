"""cook: the Panda on a planar base. Robot configuration ``[x, y, yaw, 7 arm joints]``; the original
object ``q0`` is the initial base configuration ``[x, y, yaw]``."""

from __future__ import annotations

from typing import Any

from domains.panda import start_conf
from domains.transport.model import PickPlaceModel


class CookModel(PickPlaceModel):
    def q0(self) -> list[float]:
        return start_conf("mobile_panda", self.scene.robot.base)

    def initial_values(self) -> dict[str, Any]:
        values = super().initial_values()
        values["q0"] = self.q0()[:3]
        return values
