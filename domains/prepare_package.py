"""``prepare`` of a domain package's problem (the ``package`` row of ``domains.families.DOMAINS``): the
package loaded (once per process, ``domains.package.load``), its problem parsed against its PDDL, the
objects' values checked, STREAM_INFO's eager tests run, and its state model."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from domains.families import PACKAGE
from domains.prepare import JobInputError, PackagePreparedJob, optimistic_values

if TYPE_CHECKING:
    from services.planner.domain_model import DecisionKind


def prepare_package_task(
    task: dict[str, Any], optimistic: dict[str, float] | None = None, *, problem_file: str | None = None
) -> PackagePreparedJob:
    """A package task (a PackageTask's dict); ``problem_file`` names its problem in messages."""
    return prepare_package(
        task["package"],
        task.get("problem"),
        task.get("values") or {},
        problem_file=problem_file or "problem.pddl",
        problem_name=task.get("problem_name"),
        seed=int(task.get("seed") or 0),
        optimistic=optimistic,
    )


def prepare_package(
    name: str,
    problem: str | None,
    values: dict[str, Any],
    *,
    problem_file: str = "problem.pddl",
    problem_name: str | None = None,
    seed: int = 0,
    optimistic: dict[str, float] | None = None,
) -> PackagePreparedJob:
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
        from domains.eager import evaluate_eager
        from domains.package_eval import StreamBroken

        assert world is not None
        try:
            evaluate_eager(task, world, package.eager(), resolved)
        except (PackageError, StreamBroken) as exc:
            raise JobInputError(f"evaluating the eager tests before planning: {exc}") from exc
    decisions = world.decisions if world is not None else decision_kinds(package, task.streams)
    model = _package_model(package, task, resolved, decisions, world, functions)
    scene = {"family": PACKAGE, "package": name, "problem": problem, "values": resolved}
    return PackagePreparedJob(None, scene, task, model, package, world)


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
