"""The domains, in one table: every part that knows a task's ``family`` reads it from here.

``DOMAINS`` names every value a task's (or a worker's scene's) ``family`` may take: the built-in families,
``custom`` (a scene the user writes), ``package`` (a domain package's problem) and the test-only ``sleep``,
each with the backend that evaluates its streams and its ``prepare`` (task -> symbolic task, state model,
what the workers get: ``domains/prepare.py``).

Each built-in family is a domain package (``domains/package.py``) under ``domains/<name>``: its PDDL files,
its decision streams, its pybullet streams and world, its state model. Its row adds what the job service
needs besides: the number of bodies it takes (and its default), the scene generator, a description, the
lowest expansion level worth planning at, and the robot a custom scene plans with its PDDL.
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
    robot: str | None = None  # a custom scene with this robot kind plans with this family's PDDL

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
            robot="panda",
        ),
        Family(
            "cook",
            "clean every body on the sink, then cook it on the tight stove (Panda on a mobile base)",
            1,
            2,
            8,
            blurb="bodies to clean on the sink and cook on the stove",
            robot="mobile_panda",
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
PACKAGE = "package"  # a domain package's problem (domains/package.py)
SLEEP = "sleep"  # CPU-free test streams (domains/sleep_backend.py): the dispatch benchmark, fault tests

PYBULLET = "domains.pybullet.backend:PybulletBackend"
PREPARE_SCENE = "domains.prepare_scene:prepare_scene"


@dataclass(frozen=True)
class Domain:
    """One value a task's ``family`` may take."""

    name: str
    backend: str  # "module:Class" of the WorldBackend that evaluates its streams (domains/backends.py)
    # "module:function(task, optimistic, *, problem_file) -> PreparedJob" (domains/prepare.py); None: the
    # family is a worker scene's only, no job's task
    prepare: str | None
    family: Family | None = None  # a built-in family's row
    scene: bool = True  # its tasks and worker scenes are scenes (domains/scene.py)


DOMAINS: dict[str, Domain] = {
    **{name: Domain(name, PYBULLET, PREPARE_SCENE, fam) for name, fam in FAMILIES.items()},
    CUSTOM: Domain(CUSTOM, PYBULLET, PREPARE_SCENE),
    PACKAGE: Domain(
        PACKAGE,
        "domains.package_eval:PackageBackend",
        "domains.prepare_package:prepare_package_task",
        scene=False,
    ),
    SLEEP: Domain(SLEEP, "domains.sleep_backend:SleepBackend", None, scene=False),
}
CUSTOM_FAMILY_OF_ROBOT = {f.robot: f.name for f in FAMILIES.values() if f.robot is not None}
SCENE_FAMILIES = tuple(d.name for d in DOMAINS.values() if d.scene)  # what a scene's ``family`` may say


def family(name: str) -> Family:
    if name not in FAMILIES:
        raise KeyError(f"unknown task family {name!r}; choose from {', '.join(FAMILIES)}")
    return FAMILIES[name]


def domain(name: str) -> Domain:
    """The row of a task's or a worker scene's ``family``."""
    if name not in DOMAINS:
        raise KeyError(f"unknown family {name!r}; known: {', '.join(DOMAINS)}")
    return DOMAINS[name]


def scene_family(scene_family: str, robot: str) -> Family:
    """The built-in family whose PDDL and state model a scene plans with: its own, or (a custom scene) its
    robot's."""
    if scene_family in FAMILIES:
        return FAMILIES[scene_family]
    if robot not in CUSTOM_FAMILY_OF_ROBOT:
        raise KeyError(f"no PDDL domain for robot {robot!r}; use one of {', '.join(CUSTOM_FAMILY_OF_ROBOT)}")
    return FAMILIES[CUSTOM_FAMILY_OF_ROBOT[robot]]
