"""The plan file written from plain data: a domain package's plan, as ``etamp plan --out`` writes it.

A package's job runs without pydantic (``etamp plan`` starts faster without it), so its plan file is built
here as the JSON data that ``domains.plan_file.PlanFile`` (the reader's model: ``etamp validate``, the API)
would dump: the same fields in the same order, each value as pydantic's JSON mode makes it (tuples as lists;
a float that is not finite as null where the field is typed ``Any``, kept where it is typed ``float``). A
test holds the two together (what this writes, the model reads and dumps unchanged). The families' plan
files are built by the model itself (``build_plan_file``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache
from typing import Any, Literal

PLAN_FILE_VERSION = 1

# action -> parameter names, in the contract's order (all families)
ACTION_PARAMS: dict[str, tuple[str, ...]] = {
    "move_free": ("q1", "q2", "t"),
    "move_holding": ("q1", "q2", "b", "g", "t"),
    "move_base": ("bq1", "bq2", "t"),
    "move_base_holding": ("bq1", "bq2", "b", "g", "t"),
    "pick": ("b", "p", "g", "q", "t"),
    "place": ("b", "p", "g", "q", "t"),
    "clean": ("b", "r"),
    "cook": ("b", "r"),
    "detect-body": ("b", "p", "c"),
}


def action_text(action: dict[str, Any]) -> str:
    """``"place(body1, #p2, ...)"``: an action of a plan file (as JSON) by its symbolic arguments (a domain
    package's ``symbols``, the families' ``args``); without them, the values that are object names."""
    names = (
        action.get("symbols")
        or action.get("args")
        or [v for v in (action.get("values") or {}).values() if isinstance(v, str)]
    )
    return f"{action.get('name', '?')}({', '.join(map(str, names))})"


def package_plan_json(
    scene: dict[str, Any],
    params: dict[str, Sequence[str]],
    actions: Sequence[tuple[str, Sequence[Any], Sequence[str]]],
    *,
    status: Literal["succeeded", "failed", "cancelled"] = "succeeded",
    reason: str | None = None,
    time_s: float = 0.0,
    cost: float = 0.0,
    skeleton: dict[str, Any] | None = None,
    stats: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The plan file of a domain package's problem: each action's ``args`` are the concrete values of its
    parameters in order, ``values`` the same by parameter name (``params``: action -> parameter names, from
    the domain), ``symbols`` the skeleton's names."""
    bound = []
    for name, values, names in actions:
        keys = [p.lstrip("?") for p in params[name]]
        bound.append(
            {
                "name": name,
                "args": jsonable(list(values)),
                "symbols": jsonable(list(names)),
                "values": jsonable(dict(zip(keys, values, strict=True))),
                "trajectory": None,
                "grasp_index": None,
            }
        )
    return {
        "version": PLAN_FILE_VERSION,
        "status": status,
        "reason": reason,
        "time_s": float(time_s),  # a field typed float: pydantic keeps inf and nan as they are
        "cost": float(cost),
        "skeleton": None if skeleton is None else jsonable(skeleton),
        "stats": jsonable(stats or {}),
        "scene": jsonable(dict(scene)),
        "robot_dof": 0,
        "start": None,
        "actions": bound,
    }


def jsonable(value: Any) -> Any:
    """``value`` as pydantic's JSON mode dumps a field typed ``Any``: the plain JSON types as they are
    (a float that is not finite as None), lists and tuples as lists; anything else (numpy scalars, dicts
    with keys that are no strings, ...) by pydantic itself, imported then."""
    kind = type(value)
    if kind is str or kind is int or kind is bool or value is None:
        return value
    if kind is float:
        return value if math.isfinite(value) else None
    if kind is list or kind is tuple:
        return [jsonable(v) for v in value]
    if kind is dict and all(type(k) is str for k in value):
        return {k: jsonable(v) for k, v in value.items()}
    return _any().dump_python(value, mode="json")


@cache
def _any() -> Any:
    from pydantic import TypeAdapter

    return TypeAdapter(Any)
