"""From a job's task to what the planner needs: the scene, its symbolic task and its domain model."""

from __future__ import annotations

import math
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


def prepare(task: Any, optimistic: dict[str, float] | None = None) -> PreparedJob:
    """Build and validate the scene of ``task`` (a TaskSpec), its symbolic task and its domain model.
    ``optimistic``: function name -> the value its terms take before the streams run (a job's
    ``optimistic_values``), checked against the functions the task declares."""
    data = task.model_dump() if hasattr(task, "model_dump") else dict(task)
    if data.get("family") == "package":
        return prepare_package(
            data["package"],
            data.get("problem"),
            data.get("values") or {},
            problem_name=data.get("problem_name"),
            seed=int(data.get("seed") or 0),
            optimistic=optimistic,
        )
    try:
        scene = registry.scene_from_task(task)
        symbolic = symbolic_task_for_scene(scene)
        model = registry.make_model(scene)
    except (SceneError, ValueError, KeyError) as exc:
        raise JobInputError(str(exc).strip("'\"")) from exc
    symbolic.costs.optimistic.update(optimistic_values(symbolic, optimistic or {}))
    return PreparedJob(scene, scene.model_dump(mode="json"), symbolic, model)


def optimistic_values(task: Any, given: dict[str, float]) -> dict[str, float]:
    """``given`` (function name -> value) by lower-case name, each a function the task declares and a
    non-negative number; a JobInputError names the first that is not."""
    declared = (set(task.domain.function_params) | {f.name for f in task.costs.functions}) - {"total-cost"}
    out: dict[str, float] = {}
    for key, value in given.items():
        name = str(key).strip().lower()
        if name not in declared:
            known = ", ".join(sorted(declared)) or "none"
            raise JobInputError(
                f"optimistic value {key!r}: the task declares no such function (declared: {known})"
            )
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
            or value < 0
        ):
            raise JobInputError(f"optimistic value {key!r}: {value!r} is not a non-negative number")
        out[name] = float(value)
    return out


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
    name: str,
    problem: str | None,
    values: dict[str, Any],
    *,
    problem_file: str = "problem.pddl",
    problem_name: str | None = None,
    seed: int = 0,
    optimistic: dict[str, float] | None = None,
) -> PreparedJob:
    """A domain package's problem (PDDL text, or ``problem_name`` from its ``PROBLEMS``, run with ``seed``):
    the parsed task, the values by object (checked against the stream functions' type hints), what
    STREAM_INFO asks for before planning (eager tests, optimistic values) and a state model (the package's
    own ``state_model`` hook, else the generic PDDL semantics)."""
    from domains.package import PackageError, decision_kinds, load, resolve_values
    from domains.package_problem import python_problem
    from domains.package_values import check_values
    from services.planner.pddl.sexpr import PddlSyntaxError
    from services.planner.skeletons import SymbolicTask

    try:
        package = load(name)
        context = list(package.context)
        if problem_name is not None:
            if problem is not None or values:
                raise JobInputError("give either a problem (and its values) or a problem_name, not both")
            problem, values = python_problem(package, problem_name, seed)
            problem_file = f"PROBLEMS[{problem_name!r}]"
            context += list(values)  # the problem's own context values are no objects
        if problem is None:
            raise JobInputError("a package task needs a problem (PDDL text) or a problem_name")
        task = SymbolicTask.from_texts(
            package.domain_text,
            package.stream_text,
            problem,
            name=f"{name}-problem",
            files=(str(package.domain_pddl), str(package.stream_pddl), problem_file),
        )
        resolved = resolve_values(
            [o for o, _ in (*task.domain.constants, *task.problem.objects)], values, problem_file, context
        )
        if not package.per_world:  # before make_world, which may trip over a wrong value
            check_values(package, task.streams, task.problem.init, resolved)
        world = _coordinator_world(package, task, resolved)
        if world is not None and package.per_world:  # the stream map exists once the world does
            check_values(package, task.streams, task.problem.init, resolved, world.streams)
    except (PackageError, PddlSyntaxError) as exc:
        raise JobInputError(str(exc)) from exc
    functions = world.functions if world is not None else package.functions
    task.costs.values = _function_values(package, functions, resolved)
    task.costs.optimistic.update(optimistic_values(task, optimistic or {}))
    task.costs.opt_fn = _opt_fn(package, resolved)
    task.concrete_only = package.concrete_only()
    if package.eager():
        from domains.package_eval import StreamBroken
        from services.coordinator.eager import evaluate_eager

        assert world is not None
        try:
            evaluate_eager(task, world, package.eager(), resolved)
        except (PackageError, StreamBroken) as exc:
            raise JobInputError(f"evaluating the eager tests before planning: {exc}") from exc
    decisions = world.decisions if world is not None else decision_kinds(package, task.streams)
    model = _package_model(package, task, resolved, decisions, world, functions)
    scene = {"family": "package", "package": name, "problem": problem, "values": resolved}
    return PreparedJob(None, scene, task, model, package)


def _coordinator_world(package: Any, task: Any, values: dict[str, Any]) -> Any:
    """The package's world here on the coordinator, when planning needs it before the search: a stream
    map that is a function of the world (to check it, and for its FUNCTIONS), eager tests, discrete
    decisions (their choices). None otherwise (a world may be costly: pybullet)."""
    from domains.package import decision_kinds
    from domains.package_eval import PackageBackend

    discrete = not package.per_world and "discrete" in decision_kinds(package, task.streams).values()
    if not (package.per_world or package.eager() or discrete):
        return None
    return PackageBackend().build_world({"package": package.name, "values": values})


def _opt_fn(package: Any, values: dict[str, Any]) -> Any:
    """CostSpec.opt_fn from STREAM_INFO's FunctionInfo(opt_fn=...): called with the concrete values, an
    argument not computed yet as domains.pddlstream.Unknown."""
    fns = package.opt_fns()
    if not fns:
        return None
    from domains.package import as_arrays
    from domains.pddlstream import Unknown

    def value(function: str, args: tuple[str, ...], optimistic: tuple[bool, ...]) -> float | None:
        fn = fns.get(function)
        if fn is None:
            return None
        concrete = [Unknown(a) if o else values.get(a, a) for a, o in zip(args, optimistic, strict=True)]
        if package.numpy:
            concrete = [c if isinstance(c, Unknown) else as_arrays(c) for c in concrete]
        try:
            return float(fn(*concrete))
        except Exception as exc:
            raise JobInputError(
                f"STREAM_INFO[{function!r}].opt_fn of {package.name!r} raised {type(exc).__name__}: {exc}"
            ) from exc

    return value


def _function_values(package: Any, functions: dict[str, Any], values: dict[str, Any]) -> Any:
    """``CostSpec.values``: FUNCTIONS on the concrete values of original objects (for the top-k order)."""

    def value(function: str, args: tuple[str, ...]) -> float | None:
        fn = functions.get(function)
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
    package: Any,
    task: Any,
    values: dict[str, Any],
    decisions: dict[str, DecisionKind],
    world: Any,
    functions: dict[str, Any],
) -> Any:
    from services.planner.generic_model import GenericModel

    own = package.hook("state_model")
    if own is not None:
        return own(values, task)

    def choices(stream: str, inputs: Any, state: Any) -> list[Any]:
        """The whole output space of a discrete decision: every item of its (finite) generator."""
        from services.planner.evaluation import EvalRequest

        assert world is not None
        result = world.evaluate(EvalRequest(stream, tuple(inputs), state, seed=0, samples=1000))
        return result.outputs if result.ok else []

    distance = package.hook("distance")
    return GenericModel(task, values, decisions, choices=choices, distance=distance, functions=functions)
