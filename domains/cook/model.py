"""cook: the Panda on a planar base. Robot configuration ``[x, y, yaw, 7 arm joints]``; the original
object ``q0`` is the initial base configuration ``[x, y, yaw]``."""

from __future__ import annotations

from typing import Any

from domains.transport.model import PickPlaceModel

TUCK = [0.0, -1.2, 0.0, -2.9, 0.0, 1.8, 0.785]  # same as domains.pybullet.robots.TUCK


class CookModel(PickPlaceModel):
    def q0(self) -> list[float]:
        b = self.scene.robot.base
        return [b[0], b[1], b[3], *TUCK]

    def initial_values(self) -> dict[str, Any]:
        values = super().initial_values()
        values["q0"] = self.q0()[:3]
        return values
