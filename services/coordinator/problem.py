"""From a job's task to what the planner needs: the scene, its symbolic task and its domain model."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from domains import registry
from domains.families import CUSTOM_FAMILY_OF_ROBOT, FAMILIES
from domains.scene import Scene, SceneError
from domains.symbolic import symbolic_task

if TYPE_CHECKING:
    from services.planner.domain_model import DecisionKind
    from services.planner.skeletons import SymbolicTask


class JobInputError(ValueError):
    """The job cannot run as asked (invalid scene, unknown family): a reason a person can act on."""


@dataclass
class PreparedJob:
    scene: Scene | None  # None for a domain package's problem (no built-in scene)
    scene_dict: dict[str, Any]  # what the workers get: a built-in scene, or {"family": "package", ...}
    symbolic: SymbolicTask
    model: Any  # a DomainModel
    package: Any = None  # domains.package.DomainPackage of a package task


def prepare(task: Any) -> PreparedJob:
    """Build and validate the scene of ``task`` (a TaskSpec), its symbolic task and its domain model."""
    data = task.model_dump() if hasattr(task, "model_dump") else dict(task)
    if data.get("family") == "package":
        return prepare_package(data["package"], data["problem"], data.get("values") or {})
    try:
        scene = registry.scene_from_task(task)
        symbolic = symbolic_task_for_scene(scene)
        model = registry.make_model(scene)
    except (SceneError, ValueError, KeyError) as exc:
        raise JobInputError(str(exc).strip("'\"")) from exc
    return PreparedJob(scene, scene.model_dump(mode="json"), symbolic, model)


def symbolic_task_for_scene(scene: Scene) -> Any:
    if scene.family in FAMILIES:
        return symbolic_task(scene.family, [b.name for b in scene.bodies])
    return _custom_symbolic_task(scene)


def _custom_symbolic_task(scene: Scene) -> Any:
    """A user's scene: its bodies, regions, supports and goal over the PDDL of its robot's family."""
    family = CUSTOM_FAMILY_OF_ROBOT.get(scene.robot.kind)
    if family is None:
        raise JobInputError(
            f"no PDDL domain for robot {scene.robot.kind!r}; use one of {', '.join(CUSTOM_FAMILY_OF_ROBOT)}"
        )
    return symbolic_task(
        family,
        [b.name for b in scene.bodies],
        name=scene.name or "custom",
        regions=[r.name for r in scene.regions],
        supports={b.name: _support_region(scene, b) for b in scene.bodies},
        goal=scene.goal,
    )


def _support_region(scene: Scene, body: Any) -> str | None:
    """The region whose area contains the body's centre and whose surface its bottom rests on."""
    for r in scene.regions:
        inside = all(abs(body.pose[i] - r.center[i]) <= r.size[i] / 2 for i in range(2))
        if inside and abs(body.pose[2] - body.size[2] / 2 - scene.region_top(r.name)) < 5e-3:
            return r.name
    return None


def prepare_package(
    name: str, problem: str, values: dict[str, Any], *, problem_file: str = "problem.pddl"
) -> PreparedJob:
    """A domain package's problem: the parsed task (its streams all implemented), the values by object and
    a state model (the package's own ``model`` hook, else the generic PDDL semantics)."""
    from domains.package import PackageError, check_streams, decision_kinds, load, resolve_values
    from domains.package_values import check_values
    from services.planner.pddl.sexpr import PddlSyntaxError
    from services.planner.skeletons import SymbolicTask

    try:
        package = load(name)
        task = SymbolicTask.from_texts(
            package.domain_text,
            package.stream_text,
            problem,
            name=f"{name}-problem",
            files=(str(package.domain_pddl), str(package.stream_pddl), problem_file),
        )
        sfile_functions = task.costs.functions
        check_streams(package, task.streams, sfile_functions)
        resolved = resolve_values(
            [o for o, _ in (*task.domain.constants, *task.problem.objects)],
            values,
            problem_file,
            package.context,
        )
        check_values(package, task.streams, task.problem.init, resolved)
    except (PackageError, PddlSyntaxError) as exc:
        raise JobInputError(str(exc)) from exc
    task.costs.values = _function_values(package, resolved)
    decisions = decision_kinds(package, task.streams)
    model = _package_model(package, task, resolved, decisions)
    scene = {"family": "package", "package": name, "problem": problem, "values": resolved}
    return PreparedJob(None, scene, task, model, package)


def _function_values(package: Any, values: dict[str, Any]) -> Any:
    """``CostSpec.values``: FUNCTIONS on the concrete values of original objects (for the top-k order)."""

    def value(function: str, args: tuple[str, ...]) -> float | None:
        fn = package.functions.get(function)
        if fn is None:
            return None
        try:
            return float(fn(*(values.get(a, a) for a in args)))
        except Exception as exc:
            raise JobInputError(
                f"FUNCTIONS[{function!r}] of {package.name!r} raised {type(exc).__name__}: {exc} on {args}"
            ) from exc

    return value


def _package_model(
    package: Any, task: Any, values: dict[str, Any], decisions: dict[str, DecisionKind]
) -> Any:
    from domains.package_eval import PackageWorld
    from services.planner.generic_model import GenericModel

    own = package.hook("state_model")
    if own is not None:
        return own(values, task)
    discrete = [s for s, kind in decisions.items() if kind == "discrete"]
    world = PackageWorld({"package": package.name, "values": values}) if discrete else None

    def choices(stream: str, inputs: Any, state: Any) -> list[Any]:
        """The whole output space of a discrete decision: every item of its (finite) generator."""
        from services.planner.evaluation import EvalRequest

        assert world is not None
        result = world.evaluate(EvalRequest(stream, tuple(inputs), state, seed=0, samples=1000))
        return result.outputs if result.ok else []

    distance = package.hook("distance")
    return GenericModel(
        task, values, decisions, choices=choices, distance=distance, functions=package.functions
    )
