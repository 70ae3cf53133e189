"""From a job's task to what the planner needs: asked of the task's domain (``domains.prepare``).

The names the coordinator, the API's submission checks and the commands have always imported from here;
the work is the domains': ``domains/prepare.py`` (the dispatch by the one table, ``PreparedJob``),
``domains/prepare_scene.py`` (the built-in families, custom scenes) and ``domains/prepare_package.py``
(a domain package's problem).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from domains.prepare import (
    JobInputError,
    PackagePreparedJob,
    PreparedJob,
    ScenePreparedJob,
    optimistic_values,
    prepare,
)
from domains.prepare_package import prepare_package

if TYPE_CHECKING:
    from domains.scene import Scene

__all__ = [
    "JobInputError",
    "PackagePreparedJob",
    "PreparedJob",
    "ScenePreparedJob",
    "optimistic_values",
    "prepare",
    "prepare_package",
    "symbolic_task_for_scene",
]


def symbolic_task_for_scene(scene: Scene) -> Any:
    """``domains.prepare_scene.symbolic_task_for_scene``, imported when asked for: the scenes' modules
    (pydantic) stay out of a domain package's job."""
    from domains.prepare_scene import symbolic_task_for_scene as for_scene

    return for_scene(scene)
