"""/tasks: the task families a job can name, their parameters, and the JSON schema of a custom scene."""

from __future__ import annotations

from typing import get_args

from fastapi import APIRouter

from api.schemas import TaskFamily, TasksView
from api.service import ServiceDep
from domains.families import FAMILIES as BUILT_IN
from domains.scene import Scene
from services.coordinator.spec import (
    MAX_BUDGET_S,
    MAX_K,
    CookTask,
    CustomTask,
    JobSpec,
    PackageTask,
    RegraspTask,
    TransportTask,
)

router = APIRouter(tags=["tasks"])

_FAMILIES = (
    (TransportTask, BUILT_IN["transport"].description),
    (CookTask, BUILT_IN["cook"].description),
    (RegraspTask, BUILT_IN["regrasp"].description),
    (CustomTask, "your own scene and goal (see scene_schema)"),
)


@router.get("/tasks", response_model=TasksView, summary="task families, their parameters, the scene schema")
def list_tasks(service: ServiceDep) -> TasksView:
    families = []
    for cls, description in _FAMILIES:
        [family] = get_args(cls.model_fields["family"].annotation)
        example = {"family": family} if cls is not CustomTask else {"family": family, "scene": {}}
        families.append(
            TaskFamily(
                family=family, description=description, parameters=cls.model_json_schema(), example=example
            )
        )
    s = service.settings
    package = _package_family(s.allowed_packages)
    if package is not None:
        families.append(package)
    return TasksView(
        families=families,
        job_parameters=JobSpec.model_json_schema(),
        scene_schema=Scene.model_json_schema(),
        limits={
            "k": {"min": 1, "max": MAX_K},
            "budget_s": {"exclusive_min": 0, "max": MAX_BUDGET_S},
            "request_body_bytes": s.max_body_bytes,
            "scene_bytes": s.max_scene_bytes,
            "scene_bodies": s.max_scene_bodies,
            "problem_objects": s.max_problem_objects,
        },
    )


def _package_family(allowed: list[str]) -> TaskFamily | None:
    """The ``package`` family when this service allows any domain package: the allowed names as an enum,
    each package's first line of documentation, and an example problem when the package ships one."""
    if not allowed:
        return None
    from domains.package import PackageError, example_problem, load

    schema = PackageTask.model_json_schema()
    props = schema["properties"]
    props["package"]["enum"] = list(allowed)
    props["problem"]["contentMediaType"] = "text/x-pddl"
    described, example = [], None
    for name in allowed:
        try:
            pkg = load(name)
        except PackageError as exc:
            described.append(f"{name}: unavailable ({exc})")
            continue
        described.append(f"{name}: {pkg.description}" if pkg.description else name)
        if example is None and (found := example_problem(pkg)) is not None:
            example = {"family": "package", "package": name, "problem": found[0], "values": found[1]}
    return TaskFamily(
        family="package",
        description="a problem of a domain package: " + "; ".join(described),
        parameters=schema,
        example=example or {"family": "package", "package": allowed[0], "problem": "", "values": {}},
    )
