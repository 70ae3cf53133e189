"""The built-in families as domain packages: their pybullet streams in the package calling convention.

A built-in family's package (``domains/transport``, ``cook``, ``regrasp``) takes its scene among its
values, under ``scene`` (a context value: not an object of the problem): ``make_world`` builds the pybullet
world of that scene, and each stream is called with the concrete inputs plus ``world``, ``state`` (the
family model's state: bodies, robot, what is held), ``seed`` and ``samples``, and answers with
:class:`~domains.package.Output` tuples or a :class:`~domains.package.Failure` (its reason, blockers,
certainty). The job service runs the families through the same streams by their scenes (the ``pybullet``
backend); this module is what lets ``etamp plan --package domains.transport`` run them as any package.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from domains.package import Failure, Output
from domains.pybullet.lazy_rng import lazy_rng

CONTEXT = ("scene",)


def _adapt(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def stream(*inputs: Any, world: Any, state: Any, seed: int, samples: int = 1) -> list[Output]:
        result = fn(world, state, list(inputs), lazy_rng(seed), max(1, samples), seed)
        if not result.ok:
            raise Failure(
                result.reason or f"{name}: no output", blockers=result.blockers, certain=result.certain
            )
        return [Output(tuple(out), cost=result.cost) for out in result.outputs]

    stream.__name__ = name.replace("-", "_")
    return stream


def streams(names: tuple[str, ...]) -> dict[str, Callable[..., Any]]:
    from domains.pybullet.streams import STREAMS

    return {n: _adapt(n, STREAMS[n]) for n in names}


def lazy_streams(names: tuple[str, ...]) -> Callable[[str], Any]:
    """A family module's ``__getattr__``: ``STREAMS`` imports pybullet, so only when a worker (or the
    package loader) asks for it."""

    def module_getattr(name: str) -> Any:
        if name == "STREAMS":
            return streams(names)
        raise AttributeError(name)

    return module_getattr


def make_world(values: dict[str, Any]) -> Any:
    from domains.pybullet.world import World
    from domains.scene import parse_scene

    if "scene" not in values:
        raise ValueError("a built-in family's values need its scene under 'scene'")
    return World(parse_scene(values["scene"]))


def close_world(world: Any) -> None:
    world.close()


def validate(plan: dict[str, Any]) -> list[str]:
    """The independent validator's issues with the plan, rewritten as the built-in plan file of its scene
    (the trajectories lifted out of the actions' values, which are in the schema's parameter order)."""
    from domains.plan_file import build_plan_file
    from services.validator import validate_plan

    scene = plan["scene"]["values"]["scene"]
    actions = [(a["name"], list(a["values"].values()), a.get("symbols") or []) for a in plan["actions"]]
    built = build_plan_file(scene, actions, status=plan.get("status", "succeeded")).model_dump(mode="json")
    report = validate_plan(built)
    return [] if report.ok else [i.message for i in report.issues]
