"""The built-in task families, in one table: every part that knows a family reads it from here.

Each family is a domain package (``domains/package.py``) under ``domains/<name>``: its PDDL files, its
decision streams, its pybullet streams and world, its state model. The table adds what the job service
needs besides: the number of bodies it takes (and its default), the scene generator, a description, and
the lowest expansion level worth planning at.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Family:
    name: str
    description: str
    min_bodies: int = 1
    default_bodies: int = 1
    max_bodies: int = 1
    min_level: int = 0  # never plan below this optimistic-expansion level
    blurb: str = ""  # one phrase for the bodies parameter

    @property
    def package(self) -> str:
        """Its domain package's module."""
        return f"domains.{self.name}"

    @property
    def generator(self) -> str:
        """``module:function(bodies, seed) -> Scene``."""
        return f"domains.{self.name}.scene:generate"

    @property
    def problem_module(self) -> str:
        """Module with ``problem_pddl(bodies, **kw) -> str``."""
        return f"domains.{self.name}.problem"

    @property
    def fixed_bodies(self) -> bool:
        return self.min_bodies == self.max_bodies


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family(
            "transport",
            "move the short green body1 from region1 onto region2; taller bodies block the way "
            "(Panda, fixed base)",
            1,
            2,
            6,
            blurb="1 target plus up to 5 taller blockers",
        ),
        Family(
            "cook",
            "clean every body on the sink, then cook it on the tight stove (Panda on a mobile base)",
            1,
            2,
            8,
            blurb="bodies to clean on the sink and cook on the stove",
        ),
        # A regrasp with a *new* grasp direction needs the grasp sampled at the intermediate table pose (level
        # 2), its IK (3) and the holding motion to the shelf (4); the goal is already reachable at level 3
        # with one grasp, so plan from level 4 so that Table IV's skeleton is among the first ones.
        Family(
            "regrasp",
            "take body1 out of a drawer (top grasp), regrasp it on the table if needed, and stand "
            "it on the shelf (side grasp)",
            min_level=4,
        ),
    )
}
CUSTOM = "custom"  # a scene the user writes, planned with the PDDL of its robot's family
CUSTOM_FAMILY_OF_ROBOT = {"panda": "transport", "mobile_panda": "cook"}
SCENE_FAMILIES = (*FAMILIES, CUSTOM)  # what a scene's ``family`` may say


def family(name: str) -> Family:
    if name not in FAMILIES:
        raise KeyError(f"unknown task family {name!r}; choose from {', '.join(FAMILIES)}")
    return FAMILIES[name]
