"""Domain packages: how a domain enters the system, in PDDLStream's conventions.

A domain package is an importable Python module, installed on the coordinator and on every worker (code
never travels over HTTP or Zenoh), with:

- ``DOMAIN_PDDL``, ``STREAM_PDDL``: paths of its domain and stream files (relative paths are relative to
  the module's own file);
- ``STREAMS: dict[str, callable]``: stream name -> function called with the concrete input values. As
  PDDLStream's ``from_gen_fn``, a stream with outputs returns an iterable (a generator is fine, it may be
  infinite) of output tuples, one tuple per new sample; an empty iterable is a failure. A test stream (no
  outputs) returns a bool. A stream declared with ``:fluents`` also gets ``fluents=[(predicate, value,
  ...), ...]``: the current facts of those predicates, with concrete values. To say why it failed (and
  which objects were in the way) a stream may raise :class:`Failure`;
- optional ``FUNCTIONS: dict[str, callable]``: ``(:function (Dist ?q1 ?q2))`` -> ``fn(q1, q2) -> float``,
  the action costs the top-k planner orders by (concrete for original objects, optimistic otherwise);
- optional ``DECISIONS: dict[str, "continuous" | "discrete"]``: the streams that are decision nodes of the
  search tree. Without it: a stream with outputs whose ``:domain`` uses no fact that a stream certifies
  (a free generator: placements, grasps) is a continuous decision, every other stream a transition (IK,
  motions, tests). A discrete decision's generator must be finite: it is the whole choice;
- optional hooks: ``make_world(values) -> world`` (built once per job on each worker; every stream then
  also gets ``world=``), ``close_world(world)``, ``distance(stream, a, b) -> float`` (Voronoi sampling of
  continuous decisions; default: Euclidean over the numbers of the output tuples), ``draw_state(
  recording, state)`` (the job's Rerun recording of a state), ``validate(plan) -> list[str]`` (problems
  of a plan file, for ``etamp validate``), ``state_model(values, task) -> DomainModel`` (the package's own
  state model instead of the generic PDDL semantics), ``CONTEXT`` (names of values that are no object of
  the problem, which ``make_world`` needs: the built-in families take their scene so).

A problem is PDDL problem text plus ``values``: a JSON object from problem object names (matched
case-insensitively, as PDDL names are) to their concrete values (any JSON); an object without a value
stands for itself (its name, as written in the problem).

A plain stream function is seeded per evaluation: Python's ``random`` and numpy's global generator start
from the job's seed and the evaluation's identity (stream and inputs), and the n-th sample of a stream
instance is the n-th item of its generator, so a plan does not depend on which worker served what.
"""

from __future__ import annotations

import importlib
import inspect
import threading
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from services.planner.domain_model import DecisionKind  # "continuous" | "discrete"

ENTRY_POINT_GROUP = "etamp.domains"
CONTEXT_KEYWORDS = ("fluents", "world", "state", "seed", "samples")


class PackageError(ValueError):
    """A domain package that cannot be used as it is: the message names it and says what to fix."""


class Failure(Exception):
    """Raised by a stream to fail with a reason: ``raise Failure("no room in red", blockers=["b"])``.

    ``blockers``: objects of the problem that were in the way (the search prefers skeletons that move them
    first); ``certain``: no output can exist for these inputs in any state.
    """

    def __init__(self, reason: str, *, blockers: Iterable[str] = (), certain: bool = False) -> None:
        super().__init__(reason)
        self.reason, self.blockers, self.certain = reason, [str(b) for b in blockers], certain


@dataclass(frozen=True)
class Output:
    """An output tuple with the motion cost it adds (eq. 13): ``yield Output((path,), cost=1.5)``."""

    values: tuple[Any, ...]
    cost: float = 0.0


@dataclass
class DomainPackage:
    """A loaded, checked domain package."""

    name: str
    module: Any
    domain_pddl: Path
    stream_pddl: Path
    streams: dict[str, Callable[..., Any]]
    functions: dict[str, Callable[..., float]] = field(default_factory=dict)
    decisions: dict[str, DecisionKind] = field(default_factory=dict)
    description: str = ""
    context: tuple[str, ...] = ()  # CONTEXT: values besides the objects' (a built-in family's scene)

    @property
    def domain_text(self) -> str:
        return self.domain_pddl.read_text()

    @property
    def stream_text(self) -> str:
        return self.stream_pddl.read_text()

    def hook(self, name: str) -> Callable[..., Any] | None:
        fn = getattr(self.module, name, None)
        return fn if callable(fn) else None

    def keywords(self, stream: str) -> frozenset[str]:
        """The context keywords (fluents, world, ...) the stream's function accepts."""
        return _keywords(self.streams[stream])


def _keywords(fn: Callable[..., Any]) -> frozenset[str]:
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return frozenset()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return frozenset(CONTEXT_KEYWORDS)
    return frozenset(p.name for p in params if p.name in CONTEXT_KEYWORDS)


_loaded: dict[str, DomainPackage] = {}
_lock = threading.Lock()


def load(name: str) -> DomainPackage:
    """Import and check the domain package ``name`` (a module path such as ``examples.blocks1d``); cached."""
    with _lock:
        if name not in _loaded:
            _loaded[name] = _load(name)
        return _loaded[name]


def _load(name: str) -> DomainPackage:
    if not name or not all(part.isidentifier() for part in name.split(".")):
        raise PackageError(
            f"{name!r} is not a module name: give a dotted Python module path such as examples.blocks1d"
        )
    try:
        module = importlib.import_module(name)
    except ImportError as exc:
        raise PackageError(
            f"domain package {name!r} cannot be imported ({exc}); install it on this machine "
            "(the coordinator and every worker need it)"
        ) from None
    missing = [a for a in ("DOMAIN_PDDL", "STREAM_PDDL", "STREAMS") if not hasattr(module, a)]
    if missing:
        raise PackageError(
            f"domain package {name!r} lacks {', '.join(missing)}: a package defines DOMAIN_PDDL, "
            "STREAM_PDDL (paths) and STREAMS (stream name -> function)"
        )
    base = Path(getattr(module, "__file__", "") or ".").resolve().parent
    files = []
    for attr in ("DOMAIN_PDDL", "STREAM_PDDL"):
        path = Path(getattr(module, attr))
        path = path if path.is_absolute() else base / path
        if not path.is_file():
            raise PackageError(f"domain package {name!r}: {attr} = {path} is not a file")
        files.append(path)
    streams = _mapping(name, module, "STREAMS", required=True)
    for stream, fn in streams.items():
        if not callable(fn):
            raise PackageError(f"domain package {name!r}: STREAMS[{stream!r}] is not callable")
    functions = _mapping(name, module, "FUNCTIONS")
    decisions = _mapping(name, module, "DECISIONS")
    for stream, kind in decisions.items():
        if kind not in ("continuous", "discrete"):
            raise PackageError(
                f"domain package {name!r}: DECISIONS[{stream!r}] is {kind!r}; use 'continuous' or 'discrete'"
            )
    doc = (getattr(module, "__doc__", None) or "").strip().splitlines()
    context = tuple(str(c) for c in getattr(module, "CONTEXT", ()) or ())
    return DomainPackage(
        name,
        module,
        files[0],
        files[1],
        {k.lower(): v for k, v in streams.items()},
        {k.lower(): v for k, v in functions.items()},
        {k.lower(): v for k, v in decisions.items()},
        doc[0] if doc else "",
        context,
    )


def _mapping(name: str, module: Any, attr: str, *, required: bool = False) -> dict[str, Any]:
    value = getattr(module, attr, None)
    if value is None and not required:
        return {}
    if not isinstance(value, Mapping):
        raise PackageError(f"domain package {name!r}: {attr} must be a dict, got {type(value).__name__}")
    return dict(value)


def check_streams(package: DomainPackage, streams: Iterable[Any], functions: Iterable[Any]) -> None:
    """Every stream the stream file declares has an implementation, and the other way round; likewise
    for the stream file's ``(:function ...)`` declarations."""
    declared = {s.name for s in streams if not s.is_rule}
    missing = sorted(declared - set(package.streams))
    if missing:
        raise PackageError(
            f"domain package {package.name!r}: STREAMS has no function for {', '.join(missing)} "
            f"(declared in {package.stream_pddl.name}); add STREAMS[{missing[0]!r}] = ..."
        )
    extra = sorted(set(package.streams) - declared)
    if extra:
        raise PackageError(
            f"domain package {package.name!r}: STREAMS names {', '.join(extra)}, which "
            f"{package.stream_pddl.name} does not declare; declare it with (:stream {extra[0]} ...)"
        )
    for fn in functions:
        if fn.name not in package.functions:
            raise PackageError(
                f"domain package {package.name!r}: FUNCTIONS has no implementation of "
                f"(:function ({fn.name} ...)) from {package.stream_pddl.name}"
            )


def decision_kinds(package: DomainPackage, streams: Iterable[Any]) -> dict[str, DecisionKind]:
    """DECISIONS, or the default: free generators (outputs, a :domain of facts no stream certifies) are
    continuous decisions; every other stream is a transition."""
    streams = [s for s in streams if not s.is_rule]
    if package.decisions:
        return {s.name: package.decisions[s.name] for s in streams if s.name in package.decisions}
    certified = {a[0] for s in streams for a in s.certified}
    return {
        s.name: "continuous" for s in streams if s.outputs and not any(a[0] in certified for a in s.domain)
    }


def resolve_values(
    problem_objects: Iterable[str],
    values: Mapping[str, Any],
    problem_file: str = "the problem",
    context: Iterable[str] = (),
) -> dict[str, Any]:
    """``values`` keyed by the problem's (lower-cased) object names; a name the problem lacks is an error,
    unless the package names it in its ``CONTEXT`` (values its world needs that are no object: a scene)."""
    names = {o.lower() for o in problem_objects}
    extra = {c.lower() for c in context}
    out: dict[str, Any] = {}
    for key, value in values.items():
        low = str(key).lower()
        if low in extra:
            out[low] = value
            continue
        if low not in names:
            close = sorted(names)[:8]
            raise PackageError(
                f"values names {key!r}, which is not an object of {problem_file} "
                f"(its objects: {', '.join(close)}{'...' if len(names) > 8 else ''})"
            )
        if low in out:
            raise PackageError(f"values gives {key!r} twice (object names are case-insensitive)")
        out[low] = value
    return out


def example_problem(package: DomainPackage) -> tuple[str, dict[str, Any]] | None:
    """(problem text, values) of the package's ``EXAMPLE = ("problem.pddl", "values.json")``,
    if it has one."""
    import json

    example = getattr(package.module, "EXAMPLE", None)
    if not example:
        return None
    base = package.domain_pddl.parent
    problem, values = (base / example[0]).read_text(), json.loads((base / example[1]).read_text())
    return problem, values


def allow_list(configured: Iterable[str] | None = None) -> list[str]:
    """The packages a service runs: the configured names, plus those registered under the
    ``etamp.domains`` entry-point group by installed distributions."""
    from importlib.metadata import entry_points

    names = list(configured or ())
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        names.append(ep.value.split(":")[0])
    return sorted(set(names))
