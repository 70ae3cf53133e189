"""Checks of a job request beyond its schema: custom scene size, and the scene against ``domains.scene``.

``JobSpec`` already bounds k, budget_s and the families' bodies. A custom scene arrives as a free dict;
here it is measured and, when the scene model exists, validated, so that a bad scene is a 422 naming the
field at submission time instead of a failed job later.
"""

from __future__ import annotations

import importlib
import typing
from typing import Any

from pydantic import BaseModel, ValidationError

from api.settings import Settings
from api.store import to_json
from services.coordinator.spec import CookTask, CustomTask, JobSpec, RegraspTask, TransportTask

SCENE_LOC: tuple[str, ...] = ("body", "task", "custom", "scene")


def scene_model() -> type[BaseModel] | None:
    """``domains.scene.Scene`` if that module exists (built by the worlds' owner), else None."""
    try:
        module = importlib.import_module("domains.scene")
    except ImportError:
        return None
    model = getattr(module, "Scene", None)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def check_job(spec: JobSpec, settings: Settings) -> list[dict[str, Any]]:
    """Problems as FastAPI validation errors (loc, msg, type); empty when the job is acceptable."""
    if not isinstance(spec.task, CustomTask):
        return []
    scene = spec.task.scene
    errors: list[dict[str, Any]] = []
    size = len(to_json(scene).encode())
    if size > settings.max_scene_bytes:
        errors.append(
            _error(
                SCENE_LOC,
                f"the scene is {size} bytes of JSON; the limit is {settings.max_scene_bytes}",
                "too_long",
            )
        )
        return errors
    bodies = scene.get("bodies")
    if isinstance(bodies, list | dict) and len(bodies) > settings.max_scene_bodies:
        errors.append(
            _error(
                (*SCENE_LOC, "bodies"),
                f"the scene has {len(bodies)} bodies; at most {settings.max_scene_bodies} are allowed",
                "too_long",
            )
        )
    model = scene_model()
    if model is not None and not errors:
        try:
            model.model_validate(scene)
        except ValidationError as exc:
            errors.extend(_error((*SCENE_LOC, *e["loc"]), e["msg"], e["type"]) for e in exc.errors())
        except (ValueError, TypeError) as exc:  # a model validator that raised outside pydantic's wrapper
            errors.append(_error(SCENE_LOC, str(exc), "value_error"))
    return errors


TASK_MODELS: dict[str, type[BaseModel]] = {
    "transport": TransportTask,
    "cook": CookTask,
    "regrasp": RegraspTask,
    "custom": CustomTask,
}


def boolean_number_errors(raw: Any) -> list[dict[str, Any]]:
    """JSON ``true``/``false`` given for a number. Pydantic's lax mode reads them as 1/0 (so ``"seed": true``
    would run seed 1); the schema says integer, so the API rejects them, naming the field."""
    if not isinstance(raw, dict):
        return []
    errors = _bools(JobSpec, raw, ("body",))
    task = raw.get("task")
    if isinstance(task, dict) and isinstance(task.get("family"), str) and task["family"] in TASK_MODELS:
        errors += _bools(TASK_MODELS[task["family"]], task, ("body", "task", task["family"]))
    return errors


def _bools(model: type[BaseModel], data: dict[str, Any], prefix: tuple[str, ...]) -> list[dict[str, Any]]:
    errors = []
    for name, field in model.model_fields.items():
        kinds = typing.get_args(field.annotation) or (field.annotation,)
        numeric = [k for k in kinds if k in (int, float)]
        if numeric and isinstance(data.get(name), bool):
            kind = "integer" if int in numeric else "number"
            errors.append(
                _error((*prefix, name), f"Input should be a valid {kind}, not a boolean", f"{kind}_type")
            )
    return errors


def _error(loc: tuple[Any, ...], msg: str, kind: str) -> dict[str, Any]:
    return {"loc": list(loc), "msg": msg, "type": kind}
