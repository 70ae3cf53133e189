"""PDDLStream's names for a domain package: a port of a PDDLStream example keeps its run.py's stream map.

    from domains.pddlstream import from_fn, from_gen_fn, from_list_fn, from_test, Output, StreamInfo

    STREAMS = {
        "s-grasp": from_fn(lambda b: Output(GRASP)),   # one output tuple, or None: no output
        "s-region": from_gen_fn(pose_gen),             # a generator of output tuples (None: none this time)
        "s-ik": from_fn(inverse_kin_fn),
        "t-cfree": from_test(lambda *args: not collision_test(*args)),
        "dist": distance_fn,                           # a (:function ...) of the stream file
    }
    STREAM_INFO = {"t-region": StreamInfo(eager=True, p_success=0)}

The wrappers mean what PDDLStream's ``pddlstream.language.generator`` functions mean:

- ``from_gen_fn(gen_fn)``: ``gen_fn(*inputs)`` returns an iterable of output tuples, possibly endless; the
  n-th item is the stream instance's n-th sample; an item ``None`` is a sample without output (a failed
  attempt; the generator may still give more later).
- ``from_fn(fn)``: ``fn(*inputs)`` returns one output tuple, or ``None`` for no output. A function of its
  inputs: one sample, and by default a transition of the search, never a decision.
- ``from_test(test)``: ``test(*inputs)`` is true or false (any truth value: a numpy bool too); for streams
  without ``:outputs``.
- ``from_list_fn(list_fn)``: ``list_fn(*inputs)`` returns the list of all its output tuples at once (or
  ``None``); a free one (its ``:domain`` certified by no stream) is by default a *discrete* decision whose
  choices are that list.
- ``from_sampler(sampler)``: ``sampler(*inputs)`` called again for every sample (PDDLStream's name).

``Output(*values)`` is PDDLStream's: the tuple of a stream's output values (``Output(GRASP)`` is
``(GRASP,)``); ``Output(q, cost=1.5)`` adds the motion cost eq. 13 counts. ``And``, ``Or``, ``Not``,
``Imply``, ``Equal``, ``Exists``, ``ForAll`` and ``TOTAL_COST`` build a problem's ``(init, goal)`` as in
PDDLStream (see ``PROBLEMS`` in :mod:`domains.package`).

``StreamInfo`` and ``FunctionInfo`` carry what PDDL cannot say, with PDDLStream's meanings:

- ``eager=True`` (a test stream): evaluated before planning on every concrete input its ``:domain`` allows
  in the problem's ``:init``; what it certifies there becomes a fact of the problem, what it refuses is
  never assumed for those inputs.
- ``p_success``: the probability that an evaluation succeeds. ``0`` means the stream is never assumed to
  succeed on inputs that are not concrete yet (PDDLStream gives it an infinite effort): it holds only
  where it was evaluated (with ``eager=True``: before planning). Between 0 and 1 it is accepted and has
  no effect here: the search learns each stream's success from its own evaluations.
- ``FunctionInfo(opt_fn=fn)``: the optimistic value of a ``(:function ...)`` before its arguments are
  computed, ``fn(*values)`` (an argument not yet computed arrives as an :class:`Unknown`); a job's
  ``optimistic_values`` (``etamp plan --optimistic-value NAME=V``) overrides it.
- The rest of PDDLStream's settings (``defer_fn``, ``overhead``, ``negate``, ``verbose``, ...) are accepted
  so a copied info dict loads, and have no effect: the search orders and defers evaluations itself. The
  defer functions (``defer_shared``, ``get_defer_any_unbound()``, ...) are here under their names for the
  same reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, NamedTuple

__all__ = [
    "EQ",
    "TOTAL_COST",
    "And",
    "Equal",
    "Exists",
    "ForAll",
    "FunctionInfo",
    "Imply",
    "Not",
    "Or",
    "Output",
    "Problem",
    "StreamFn",
    "StreamInfo",
    "Unknown",
    "defer_shared",
    "defer_unique",
    "from_fn",
    "from_gen_fn",
    "from_list_fn",
    "from_sampler",
    "from_test",
    "get_defer_all_unbound",
    "get_defer_any_unbound",
    "never_defer",
]

TOTAL_COST = "total-cost"
EQ = "="

# ---- the stream wrappers ----------------------------------------------------------------------------------
GEN, FN, TEST, LIST = "gen", "fn", "test", "list"  # StreamFn.kind


class StreamFn:
    """A stream function wrapped by one of PDDLStream's wrappers: ``fn`` (the user's own function, whose
    signature says which context keywords it takes) and ``kind``. Calling it gives what a plain package
    stream returns: an iterator of output tuples (``None`` items: samples without output), or a bool."""

    __slots__ = ("fn", "kind")

    def __init__(self, fn: Callable[..., Any], kind: str) -> None:
        if not callable(fn):
            raise TypeError(f"from_{kind} wraps a function, got {type(fn).__name__}")
        self.fn, self.kind = fn, kind

    def __call__(self, *args: Any, **kw: Any) -> Any:
        if self.kind == TEST:
            return bool(self.fn(*args, **kw))
        if self.kind == GEN:
            return iter(self.fn(*args, **kw))
        if self.kind == FN:
            return _one(self.fn(*args, **kw))
        return iter(self.fn(*args, **kw) or ())

    @property
    def finite(self) -> bool:
        """The whole output is known after one call (from_fn, from_list_fn)."""
        return self.kind in (FN, LIST)

    def __repr__(self) -> str:
        return f"from_{self.kind}({getattr(self.fn, '__name__', self.fn)!r})"


def _one(outputs: Any) -> Iterator[Any]:
    return iter(() if outputs is None else (outputs,))


def from_gen_fn(gen_fn: Callable[..., Iterable[Any]]) -> StreamFn:
    """A generator function: one output tuple per item (``None``: no output at that sample)."""
    return StreamFn(gen_fn, GEN)


def from_fn(fn: Callable[..., Any]) -> StreamFn:
    """A function returning one output tuple, or None."""
    return StreamFn(fn, FN)


def from_test(test: Callable[..., Any]) -> StreamFn:
    """A test: true or false."""
    return StreamFn(test, TEST)


def from_list_fn(list_fn: Callable[..., Any]) -> StreamFn:
    """A function returning the list of all its output tuples."""
    return StreamFn(list_fn, LIST)


def from_sampler(sampler: Callable[..., Any], max_attempts: float = math.inf) -> StreamFn:
    """``sampler(*inputs)`` once per sample (an output tuple or None), at most ``max_attempts`` times."""

    def gen_fn(*inputs: Any) -> Iterator[Any]:
        attempts = 0
        while attempts < max_attempts:
            attempts += 1
            yield sampler(*inputs)

    gen_fn.__name__ = getattr(sampler, "__name__", "sampler")
    return StreamFn(gen_fn, GEN)


class Output(tuple[Any, ...]):
    """PDDLStream's ``Output(*values)``: the tuple of a stream's output values, with an optional motion
    ``cost`` (eq. 13)."""

    cost: float

    def __new__(cls, *values: Any, cost: float = 0.0) -> Output:
        out = super().__new__(cls, values)
        out.cost = float(cost)
        return out


# ---- per-stream settings ----------------------------------------------------------------------------------
class StreamInfo:
    """PDDLStream's ``StreamInfo``: what PDDL cannot say about a stream (see the module's docstring)."""

    def __init__(
        self,
        eager: bool = False,
        p_success: float | None = None,
        *,
        opt_fn: Callable[..., float] | None = None,
        **ignored: Any,
    ) -> None:
        self.eager = bool(eager)
        self.p_success = p_success
        self.opt_fn = opt_fn
        self.ignored = dict(ignored)  # PDDLStream settings without effect here (defer_fn, overhead, ...)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(eager={self.eager}, p_success={self.p_success})"


class FunctionInfo(StreamInfo):
    """PDDLStream's ``FunctionInfo``: ``opt_fn`` gives a ``(:function ...)``'s optimistic value."""


@dataclass(frozen=True)
class Unknown:
    """An argument of ``opt_fn`` that no stream has computed yet (``name``: its placeholder, e.g. opt-3)."""

    name: str


def never_defer(*args: Any, **kwargs: Any) -> bool:
    return False


def defer_shared(*args: Any, **kwargs: Any) -> bool:
    return True


def defer_unique(result: Any, *args: Any, **kwargs: Any) -> bool:
    return False


def get_defer_any_unbound(unique: bool = False) -> Callable[..., bool]:
    return never_defer


def get_defer_all_unbound(inputs: str = "", unique: bool = False) -> Callable[..., bool]:
    return never_defer


# ---- problems ---------------------------------------------------------------------------------------------
class Problem(NamedTuple):
    """What a ``PROBLEMS`` function may return instead of ``(init, goal)``: ``context`` adds values that
    are no object of the problem (``make_world`` gets them with the objects' values: PDDLStream's
    per-problem data such as a ``tamp_problem.regions`` that its stream map closes over)."""

    init: list[Any]
    goal: Any
    context: Mapping[str, Any] = MappingProxyType({})


def And(*expressions: Any) -> Any:
    return expressions[0] if len(expressions) == 1 else ("and", *expressions)


def Or(*expressions: Any) -> Any:
    return expressions[0] if len(expressions) == 1 else ("or", *expressions)


def Not(expression: Any) -> Any:
    return ("not", expression)


def Imply(expression1: Any, expression2: Any) -> Any:
    return ("imply", expression1, expression2)


def Equal(expression1: Any, expression2: Any) -> Any:
    return (EQ, expression1, expression2)


def Exists(args: Any, expression: Any) -> Any:
    return ("exists", tuple(args), expression)


def ForAll(args: Any, expression: Any) -> Any:
    return ("forall", tuple(args), expression)
