"""Domain packages: how a domain enters the system, in PDDLStream's conventions.

A domain package is an importable Python module, installed on the coordinator and on every worker (code
never travels over HTTP or Zenoh), with:

- ``DOMAIN_PDDL``, ``STREAM_PDDL``: paths of its domain and stream files (relative paths are relative to
  the module's own file);
- ``STREAMS``: the stream map, stream name -> function of the concrete input values, as a PDDLStream
  example's run.py writes it: wrapped with ``domains.pddlstream``'s ``from_gen_fn`` (a generator of output
  tuples), ``from_fn`` (one output tuple, or None), ``from_test`` (true or false) or ``from_list_fn`` (the
  list of all output tuples), or plain: a function that returns an iterable of output tuples (as
  ``from_gen_fn``; an empty one is a failure) for a stream with outputs, a bool for a test. An item ``None``
  is a sample without output. A name the stream file declares as a ``(:function ...)`` goes with
  ``FUNCTIONS`` (``"dist": distance_fn``, as in PDDLStream's map). ``STREAMS`` may also be a function of the
  world, ``STREAMS(world) -> dict``: the map PDDLStream builds per problem (run.py's closures over
  ``tamp_problem.regions``), made once per world. A stream declared with ``:fluents`` also gets
  ``fluents=[(predicate, value, ...), ...]``: the current facts of those predicates, with concrete values.
  To say why it failed (and which objects were in the way) a stream may raise :class:`Failure`;
- optional ``FUNCTIONS: dict[str, callable]``: ``(:function (Dist ?q1 ?q2))`` -> ``fn(q1, q2) -> float``,
  the action costs the top-k planner orders by (concrete for original objects, optimistic otherwise). A
  declared function that no action's cost uses may be left out;
- optional ``NUMPY = True``: every numeric list among the values a function gets (stream inputs,
  ``fluents``, FUNCTIONS' arguments, ``make_world``'s values) arrives as a numpy array (a rectangular list
  of lists as a 2-D one), as in a PDDLStream problem whose values are arrays. Outputs may be numpy values
  either way: they travel as JSON lists;
- optional ``STREAM_INFO: dict[str, StreamInfo | FunctionInfo]`` (``domains.pddlstream``), PDDLStream's
  per-stream settings with its meanings: ``eager=True`` on a test stream evaluates it before planning on
  every concrete input the problem's ``:init`` allows (its facts become the problem's; what it refuses is
  never assumed there); ``p_success=0``: never assumed to succeed on inputs not computed yet (only
  evaluated instances hold); ``FunctionInfo(opt_fn=fn)``: a function's value before its arguments are
  computed (a job's ``optimistic_values``, ``etamp plan --optimistic-value NAME=V``, overrides it; default
  1). Other settings (``defer_fn``, ``overhead``, ...) are accepted and have no effect;
- optional ``DECISIONS: dict[str, "continuous" | "discrete"]``: the streams that are decision nodes of the
  search tree. Without it: a free generator (a stream with outputs whose ``:domain`` uses no fact that a
  stream certifies: placements, grasps) is a continuous decision, or a discrete one when it is a
  ``from_list_fn``; a ``from_fn`` stream (one output: a constant grasp, an IK solution) and every other
  stream are transitions (IK, motions, tests). A discrete decision's generator must be finite: it is the
  whole choice. A continuous decision whose generator has run out fails saying so and naming DECISIONS;
- optional ``PROBLEMS``: name -> function, or a list of functions (named by ``__name__``), returning a
  problem as PDDLStream's examples build one, ``(init, goal)`` with any values (numpy arrays too), or
  ``domains.pddlstream.Problem(init, goal, context)``: ``etamp plan --package M --problem-name NAME
  [--seed N]``, ``{"problem_name": NAME, "seed": N}`` in a job (domains/package_problem.py turns it into
  PDDL text and values, checked like any problem; the function runs with ``random`` and numpy seeded);
- optional ``EVAL_TIMEOUT_S`` (default 30): an evaluation that runs longer is cut, and the job stops with
  a message naming the stream and its inputs (in process and on the workers);
- optional hooks: ``make_world(values) -> world`` (built once per job on each worker; every stream then
  also gets ``world=``), ``close_world(world)``, ``distance(stream, a, b) -> float`` (Voronoi sampling of
  continuous decisions; default: Euclidean over the numbers of the output tuples), ``draw_state(
  recording, state)`` (the job's Rerun recording of a state), ``validate(plan) -> list[str]`` (problems
  of a plan file, for ``etamp validate``), ``state_model(values, task) -> DomainModel`` (the package's own
  state model instead of the generic PDDL semantics), ``CONTEXT`` (names of values that are no object of
  the problem, which ``make_world`` needs: the built-in families take their scene so; a PROBLEMS
  function's ``context`` values are such values).

A package is checked when it is loaded, before any problem: a stream the stream file declares without a
function, a function for a stream it does not declare, a function that takes another number of inputs
than the stream's ``:inputs``, ``from_test`` on a stream with outputs (or a generator wrapper on a test), a
used ``(:function ...)`` without an implementation, a STREAM_INFO entry for an undeclared name: each is a
:class:`PackageError` naming the stream and what to change. (A ``STREAMS`` function of the world is
checked when the world is made, on the coordinator before the job starts.)

A problem is PDDL problem text plus ``values``: a JSON object from problem object names (matched
case-insensitively, as PDDL names are) to their concrete values (any JSON); an object without a value
stands for itself (its name, as written in the problem); or a problem of ``PROBLEMS``.

A plain stream function is seeded per evaluation: Python's ``random`` and numpy's global generator start
from the job's seed and the evaluation's identity (stream and inputs), and the n-th sample of a stream
instance is the n-th item of its generator, so a plan does not depend on which worker served what.
(numpy's generator is seeded once numpy is loaded: a package that imports it at the top is covered.)
``etamp validate`` replays a plan in the world it was made in: ``make_world`` on the plan's values, each
test evaluated as a worker evaluates it.

Porting a PDDLStream example: docs/porting-from-pddlstream.md.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import math
import threading
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from domains.pddlstream import StreamFn
from services.planner.domain_model import DecisionKind  # "continuous" | "discrete"

ENTRY_POINT_GROUP = "etamp.domains"
CONTEXT_KEYWORDS = ("fluents", "world", "state", "seed", "samples")
DEFAULT_TIMEOUT_S = 30.0  # EVAL_TIMEOUT_S: below the worker pool's request timeout (60 s)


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
    """An output tuple with the motion cost it adds (eq. 13): ``yield Output((path,), cost=1.5)``.
    (``domains.pddlstream.Output(path, cost=1.5)`` is the same in PDDLStream's spelling.)"""

    values: tuple[Any, ...]
    cost: float = 0.0


@dataclass(frozen=True)
class Declared:
    """What the package's PDDL files declare, for the checks of its Python side."""

    streams: dict[str, Any]  # name -> services.planner.pddl.model.Stream (rules left out)
    functions: dict[str, Any]  # the stream file's (:function ...) declarations by name
    domain_functions: frozenset[str]  # the domain's (:functions ...)
    used_functions: frozenset[str]  # the functions some action's cost uses
    # the stream file as parsed when the package was loaded (services.planner.pddl.reader.StreamFile,
    # rules included): every world of every job in this process reads it instead of parsing it again
    stream_file: Any = None


@dataclass
class DomainPackage:
    """A loaded, checked domain package."""

    name: str
    module: Any
    domain_pddl: Path
    stream_pddl: Path
    streams: dict[str, Callable[..., Any]]  # {} when STREAMS is a function of the world
    functions: dict[str, Callable[..., float]] = field(default_factory=dict)
    decisions: dict[str, DecisionKind] = field(default_factory=dict)
    description: str = ""
    context: tuple[str, ...] = ()  # CONTEXT: values besides the objects' (a built-in family's scene)
    declared: Declared = field(default_factory=lambda: Declared({}, {}, frozenset(), frozenset()))
    # STREAMS(world): the stream map of one problem's world (PDDLStream builds its map per problem)
    stream_map: Callable[[Any], Mapping[str, Any]] | None = None
    info: dict[str, Any] = field(default_factory=dict)  # STREAM_INFO (domains.pddlstream.StreamInfo)
    numpy: bool = False  # NUMPY: numeric lists reach the package's functions as numpy arrays
    timeout_s: float = DEFAULT_TIMEOUT_S  # EVAL_TIMEOUT_S: one evaluation past this is cut
    problems: dict[str, Callable[[], Any]] = field(default_factory=dict)  # PROBLEMS: name -> (init, goal)

    @property
    def domain_text(self) -> str:
        return self.domain_pddl.read_text()

    @property
    def stream_text(self) -> str:
        return self.stream_pddl.read_text()

    @property
    def per_world(self) -> bool:
        """STREAMS is a function of the world: the stream map exists only once a world is made."""
        return self.stream_map is not None

    def hook(self, name: str) -> Callable[..., Any] | None:
        fn = getattr(self.module, name, None)
        return fn if callable(fn) else None

    def keywords(self, stream: str) -> frozenset[str]:
        """The context keywords (fluents, world, ...) the stream's function accepts."""
        return keywords_of(self.streams[stream])

    def eager(self) -> list[str]:
        """The test streams STREAM_INFO marks eager (evaluated before planning on concrete inputs)."""
        return sorted(s for s, i in self.info.items() if getattr(i, "eager", False))

    def concrete_only(self) -> frozenset[str]:
        """The streams with ``p_success=0``: never assumed to succeed on inputs not computed yet."""
        return frozenset(s for s, i in self.info.items() if getattr(i, "p_success", None) == 0)

    def opt_fns(self) -> dict[str, Callable[..., float]]:
        """FunctionInfo(opt_fn=...) by function name."""
        return {s: i.opt_fn for s, i in self.info.items() if getattr(i, "opt_fn", None) is not None}


def inner(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The user's own function behind a wrapper (domains.pddlstream's from_fn, ...)."""
    return fn.fn if isinstance(fn, StreamFn) else fn


def kind_of(fn: Any) -> str | None:
    """``gen``, ``fn``, ``test`` or ``list`` for a wrapped stream function, None for a plain one."""
    return fn.kind if isinstance(fn, StreamFn) else None


def keywords_of(fn: Callable[..., Any]) -> frozenset[str]:
    """The context keywords (fluents, world, ...) a stream function accepts."""
    try:
        params = inspect.signature(inner(fn)).parameters.values()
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
    declared = _declared(name, files[0], files[1])
    numpy = getattr(module, "NUMPY", False)
    if not isinstance(numpy, bool):
        raise PackageError(f"domain package {name!r}: NUMPY must be True or False, got {numpy!r}")
    raw = module.STREAMS
    stream_map = None
    streams: dict[str, Callable[..., Any]] = {}
    functions = {k.lower(): v for k, v in _mapping(name, module, "FUNCTIONS").items()}
    if callable(raw) and not isinstance(raw, Mapping):
        stream_map = raw  # checked when a world is made (split_stream_map)
    else:
        streams, from_map = split_stream_map(name, declared, _mapping(name, module, "STREAMS", required=True))
        twice = sorted(set(from_map) & set(functions))
        if twice:
            raise PackageError(f"domain package {name!r}: {twice[0]!r} is in both STREAMS and FUNCTIONS")
        functions.update(from_map)
    check_functions(name, declared, functions, final=stream_map is None)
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
        streams,
        arrays_in(functions) if numpy else functions,
        {k.lower(): v for k, v in decisions.items()},
        doc[0] if doc else "",
        context,
        declared,
        stream_map,
        _stream_info(name, declared, module),
        numpy,
        _timeout(name, module),
        _problems(name, module),
    )


def _mapping(name: str, module: Any, attr: str, *, required: bool = False) -> dict[str, Any]:
    value = getattr(module, attr, None)
    if value is None and not required:
        return {}
    if not isinstance(value, Mapping):
        raise PackageError(f"domain package {name!r}: {attr} must be a dict, got {type(value).__name__}")
    return dict(value)


def _declared(name: str, domain_pddl: Path, stream_pddl: Path) -> Declared:
    from services.planner.pddl.model import cost_expressions, function_terms
    from services.planner.pddl.reader import parse_domain, parse_stream_file
    from services.planner.pddl.sexpr import PddlSyntaxError

    try:
        dom = parse_domain(domain_pddl.read_text(), str(domain_pddl))
        sfile = parse_stream_file(stream_pddl.read_text(), str(stream_pddl))
    except PddlSyntaxError as exc:
        raise PackageError(f"domain package {name!r}: {exc}") from None
    used = {
        term[0]
        for act in dom.actions.values()
        for expr in cost_expressions(act.effect)
        for term in function_terms(expr)
    }
    return Declared(
        {s.name: s for s in sfile.streams if not s.is_rule},
        {f.name: f for f in sfile.functions},
        frozenset(dom.function_params),
        frozenset(used),
        sfile,
    )


def split_stream_map(
    name: str, declared: Declared, mapping: Mapping[str, Any]
) -> tuple[dict[str, Callable[..., Any]], dict[str, Callable[..., float]]]:
    """(streams, functions) of a stream map, checked against the stream file: every stream it declares has
    a function taking its inputs, and every name is declared (a ``(:function ...)`` goes with FUNCTIONS,
    as in a PDDLStream stream map)."""
    streams: dict[str, Callable[..., Any]] = {}
    functions: dict[str, Callable[..., float]] = {}
    for key, fn in mapping.items():
        low = str(key).lower()
        if not callable(fn):
            raise PackageError(f"domain package {name!r}: STREAMS[{key!r}] is not callable")
        if low not in declared.streams and (low in declared.functions or low in declared.domain_functions):
            functions[low] = fn
        else:
            streams[low] = fn
    where = "stream.pddl"
    missing = sorted(set(declared.streams) - set(streams))
    if missing:
        raise PackageError(
            f"domain package {name!r}: STREAMS has no function for {', '.join(missing)} "
            f"(declared in {where}); add STREAMS[{missing[0]!r}] = ..."
        )
    extra = sorted(set(streams) - set(declared.streams))
    if extra:
        raise PackageError(
            f"domain package {name!r}: STREAMS names {', '.join(extra)}, which {where} does not "
            f"declare; declare it with (:stream {extra[0]} ...)"
        )
    for low, fn in streams.items():
        stream = declared.streams[low]
        kind = kind_of(fn)
        if kind == "test" and stream.outputs:
            raise PackageError(
                f"domain package {name!r}: STREAMS[{low!r}] is from_test, but {where} declares outputs "
                f"{' '.join(stream.outputs)} for it; wrap it with from_fn or from_gen_fn"
            )
        if kind not in (None, "test") and not stream.outputs:
            raise PackageError(
                f"domain package {name!r}: {low} declares no :outputs in {where} (a test); wrap its "
                f"function with from_test"
            )
        _check_arity(name, f"STREAMS[{low!r}]", fn, stream.inputs, f"{low}'s :inputs")
    return streams, functions


def check_functions(
    name: str, declared: Declared, functions: Mapping[str, Callable[..., Any]], *, final: bool = True
) -> None:
    """FUNCTIONS against the stream file: each takes its function's arguments; ``final``: every declared
    function an action's cost uses has one (one that no cost uses may be left out)."""
    for low, fn in functions.items():
        if not callable(fn):
            raise PackageError(f"domain package {name!r}: FUNCTIONS[{low!r}] is not callable")
        decl = declared.functions.get(low)
        if decl is not None:
            _check_arity(name, f"FUNCTIONS[{low!r}]", fn, decl.params, f"(:function ({decl.name} ...))")
    if not final:
        return
    for low in sorted(declared.functions):
        if low not in functions and low in declared.used_functions:
            raise PackageError(
                f"domain package {name!r}: FUNCTIONS has no implementation of "
                f"(:function ({low} ...)) from stream.pddl, which an action's cost uses; add "
                f"FUNCTIONS[{low!r}] = ... (or {low!r} in STREAMS, as a PDDLStream stream map)"
            )


def _check_arity(name: str, what: str, fn: Callable[..., Any], inputs: tuple[str, ...], decl: str) -> None:
    """``fn`` must take ``len(inputs)`` positional values (context keywords aside)."""
    try:
        sig = inspect.signature(inner(fn))
    except (TypeError, ValueError):
        return  # a builtin without a signature: its first call will tell
    P = inspect.Parameter
    params = [p for p in sig.parameters.values() if p.name not in CONTEXT_KEYWORDS]
    positional = [p for p in params if p.kind in (P.POSITIONAL_ONLY, P.POSITIONAL_OR_KEYWORD)]
    required = [p for p in positional if p.default is P.empty]
    star = any(p.kind is P.VAR_POSITIONAL for p in params)
    keyword_only = [p.name for p in params if p.kind is P.KEYWORD_ONLY and p.default is P.empty]
    n = len(inputs)
    if len(required) > n or (not star and len(positional) < n) or keyword_only:
        takes = ", ".join(p.name for p in positional) + (", *" if star else "")
        raise PackageError(
            f"domain package {name!r}: {what} takes ({takes}) but {decl} are {n} value(s) "
            f"({' '.join(inputs) or 'none'}); make them agree"
            + (f" (it also requires keyword {keyword_only[0]!r})" if keyword_only else "")
        )


def _stream_info(name: str, declared: Declared, module: Any) -> dict[str, Any]:
    """STREAM_INFO, checked: names the stream file declares, PDDLStream's StreamInfo/FunctionInfo."""
    info = {str(k).lower(): v for k, v in _mapping(name, module, "STREAM_INFO").items()}
    for key, value in info.items():
        if key not in declared.streams and key not in declared.functions:
            raise PackageError(
                f"domain package {name!r}: STREAM_INFO names {key!r}, which stream.pddl does not declare"
            )
        if not hasattr(value, "eager") or not hasattr(value, "p_success"):
            raise PackageError(
                f"domain package {name!r}: STREAM_INFO[{key!r}] is a {type(value).__name__}; use "
                "domains.pddlstream.StreamInfo(...) or FunctionInfo(...)"
            )
        p = value.p_success
        if p is not None and (isinstance(p, bool) or not isinstance(p, int | float) or not 0 <= p <= 1):
            raise PackageError(
                f"domain package {name!r}: STREAM_INFO[{key!r}].p_success is {p!r}; give a number in [0, 1]"
            )
        stream = declared.streams.get(key)
        if value.eager and (stream is None or stream.outputs or stream.fluents):
            raise PackageError(
                f"domain package {name!r}: STREAM_INFO[{key!r}] is eager, which applies to test streams "
                "(no :outputs, no :fluents) here; drop eager=True"
            )
        if getattr(value, "opt_fn", None) is not None and key not in declared.functions:
            raise PackageError(
                f"domain package {name!r}: STREAM_INFO[{key!r}] has an opt_fn, which applies to a "
                "(:function ...) of stream.pddl"
            )
    return info


def _timeout(name: str, module: Any) -> float:
    value = getattr(module, "EVAL_TIMEOUT_S", DEFAULT_TIMEOUT_S)
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise PackageError(
            f"domain package {name!r}: EVAL_TIMEOUT_S must be a positive number, got {value!r}"
        )
    return float(value)


def _problems(name: str, module: Any) -> dict[str, Callable[[], Any]]:
    """PROBLEMS: a dict of name -> function, or a list of functions (named by ``__name__``, as PDDLStream's
    examples list theirs)."""
    value = getattr(module, "PROBLEMS", None)
    if value is None:
        return {}
    items = value.items() if isinstance(value, Mapping) else ((getattr(f, "__name__", ""), f) for f in value)
    out = {}
    for key, fn in items:
        if not key or not callable(fn):
            raise PackageError(
                f"domain package {name!r}: PROBLEMS gives {fn!r}; give name -> a function that returns "
                "(init, goal)"
            )
        out[str(key)] = fn
    return out


def jsonable(value: Any) -> Any:
    """numpy arrays and numbers as lists and numbers, tuples as lists: what travels as JSON."""
    if isinstance(value, tuple | list):
        return [jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if hasattr(value, "tolist") and type(value).__module__ == "numpy":  # an array or a numpy scalar
        return jsonable(value.tolist())
    return value


class seeded:
    """Python's ``random`` and (once loaded) numpy's global generator set from ``seed`` inside, restored
    after. numpy is never imported for it: a package that does not use numpy does not pay for it."""

    def __init__(self, seed: int) -> None:
        self.seed = int(seed) % (2**32)

    def __enter__(self) -> None:
        import random
        import sys

        self.saved = random.getstate()
        random.seed(self.seed)
        self.np = sys.modules.get("numpy")
        if self.np is not None:
            self.np_saved = self.np.random.get_state()
            self.np.random.seed(self.seed)

    def __exit__(self, *exc: object) -> None:
        import random

        random.setstate(self.saved)
        if self.np is not None:
            self.np.random.set_state(self.np_saved)


def as_arrays(value: Any) -> Any:
    """A JSON value with its numeric lists as numpy arrays (a rectangular list of lists: a 2-D array):
    what a NUMPY package's functions get."""
    import numpy as np

    if isinstance(value, list | tuple):
        if value and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            return np.asarray(value)
        items = [as_arrays(v) for v in value]
        if items and all(isinstance(v, np.ndarray) for v in items) and len({v.shape for v in items}) == 1:
            return np.stack(items)
        return items
    if isinstance(value, dict):
        return {k: as_arrays(v) for k, v in value.items()}
    return value


def arrays_in(functions: Mapping[str, Callable[..., Any]]) -> dict[str, Callable[..., Any]]:
    """The functions, each getting its arguments through :func:`as_arrays` (a NUMPY package's)."""

    def wrap(fn: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(fn)
        def call(*args: Any) -> Any:
            return fn(*(as_arrays(a) for a in args))

        return call

    return {k: wrap(fn) for k, fn in functions.items()}


def decision_kinds(
    package: DomainPackage, streams: Iterable[Any], fns: Mapping[str, Any] | None = None
) -> dict[str, DecisionKind]:
    """DECISIONS, or the default: a free generator (outputs, a :domain of facts no stream certifies) is a
    continuous decision, a free ``from_list_fn`` a discrete one; every other stream is a transition, and
    so is a ``from_fn`` stream (one output) whatever its domain. ``fns``: the stream functions (default:
    the package's STREAMS)."""
    streams = [s for s in streams if not s.is_rule]
    if package.decisions:
        return {s.name: package.decisions[s.name] for s in streams if s.name in package.decisions}
    fns = package.streams if fns is None else fns
    certified = {a[0] for s in streams for a in s.certified}
    kinds: dict[str, DecisionKind] = {}
    for s in streams:
        if not s.outputs or any(a[0] in certified for a in s.domain):
            continue
        kind = kind_of(fns.get(s.name))
        if kind == "fn":
            continue
        kinds[s.name] = "discrete" if kind == "list" else "continuous"
    return kinds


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
    """(problem text, values) of the package's ``EXAMPLE = ("problem.pddl", "values.json")``, else of the
    first of its ``PROBLEMS``, if it has one."""
    import json

    example = getattr(package.module, "EXAMPLE", None)
    if not example and package.problems:
        from domains.package_problem import python_problem

        return python_problem(package, next(iter(package.problems)))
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
