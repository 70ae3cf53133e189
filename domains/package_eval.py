"""Evaluating a domain package's streams: what a worker (or the coordinator, in process) runs.

``PackageBackend`` is the worker backend of the ``package`` family: its world is a :class:`PackageWorld`
(the loaded package, the problem's values, the package's own world if it has a ``make_world`` hook), and
``evaluate`` answers one :class:`EvalRequest`.

Reproducibility: a plain stream function runs with Python's ``random`` and numpy's global generator set
from the request's ``instance_seed`` (the job's seed and the stream instance), and sample ``index`` of a
stream instance is item ``index`` of its generator. Each live generator keeps its own generator states
(swapped in around every ``next``), so generators resumed on one worker in any order give the same items
as a fresh generator skipped to the index on another. A function that takes ``seed`` (the built-in
families' wrappers) is called fresh with the request's seed instead and gives ``samples`` items.

A stream that breaks the contract (raises, yields a tuple of the wrong size, yields something that is not
JSON) raises :class:`StreamBroken`, naming the stream: the job stops with that message instead of
searching on around a bug.
"""

from __future__ import annotations

import itertools
import json
import random
import sys
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from itertools import islice
from typing import Any

from domains.deadline import DeadlineExceeded, deadline
from domains.package import (
    DomainPackage,
    Failure,
    Output,
    PackageError,
    arrays_in,
    as_arrays,
    check_functions,
    decision_kinds,
    jsonable,
    keywords_of,
    load,
    seeded,
    split_stream_map,
)
from services.planner.evaluation import EvalRequest, EvalResult, EvaluatorUnavailable

MAX_LIVE = 512  # live generators kept per world (least recently used go first)


class StreamBroken(EvaluatorUnavailable):
    """A package's stream broke its contract; the message names the stream and says what it did."""


class _Live:
    """A generator in progress with its own random states (numpy's only when numpy is loaded)."""

    __slots__ = ("ended", "gen", "np_state", "pos", "py_state")

    def __init__(self, gen: Iterator[Any], py_state: Any, np_state: Any) -> None:
        self.gen, self.py_state, self.np_state, self.pos = gen, py_state, np_state, 0
        self.ended: int | None = None  # how many items it gave before it ended


class PackageWorld:
    """One job's package evaluation state on one worker thread."""

    def __init__(self, scene: dict[str, Any]) -> None:
        # the package is loaded once per process (domains.package.load) and its stream file parsed then
        self.package: DomainPackage = load(str(scene.get("package")))
        self.values: dict[str, Any] = {str(k).lower(): v for k, v in (scene.get("values") or {}).items()}
        parsed = self.package.declared.stream_file
        self.outputs = {s.name: len(s.outputs) for s in parsed.streams}
        self.fluents = {s.name: s.fluents for s in parsed.streams}
        make = self.package.hook("make_world")
        self.world = None
        if make is not None:
            self.world = make(as_arrays(self.values) if self.package.numpy else self.values)
        self.streams, self.functions = self._stream_map()
        self.decisions = decision_kinds(self.package, parsed.streams, self.streams)
        self._live: OrderedDict[tuple[Any, ...], _Live] = OrderedDict()
        self._lock = threading.Lock()
        self._accepts = {name: keywords_of(fn) for name, fn in self.streams.items()}  # inspect once

    def _stream_map(self) -> tuple[dict[str, Callable[..., Any]], dict[str, Callable[..., float]]]:
        """The package's STREAMS and FUNCTIONS; a STREAMS function of the world is called (and checked
        against the stream file) here, once per world."""
        pkg = self.package
        if pkg.stream_map is None:
            return pkg.streams, pkg.functions
        try:
            mapping = pkg.stream_map(self.world)
        except Exception as exc:
            raise PackageError(
                f"domain package {pkg.name!r}: STREAMS(world) raised {type(exc).__name__}: {exc}"
            ) from exc
        if not hasattr(mapping, "items"):
            raise PackageError(
                f"domain package {pkg.name!r}: STREAMS(world) returned {type(mapping).__name__}; "
                "return the stream map, a dict of stream name -> function"
            )
        streams, functions = split_stream_map(pkg.name, pkg.declared, mapping)
        functions = {**pkg.functions, **functions}
        check_functions(pkg.name, pkg.declared, functions)
        if pkg.numpy:  # the package's own FUNCTIONS are wrapped already
            functions.update(arrays_in({k: v for k, v in functions.items() if k not in pkg.functions}))
        return streams, functions

    def close(self) -> None:
        close = self.package.hook("close_world")
        if close is not None and self.world is not None:
            close(self.world)

    # ---- one request ---------------------------------------------------------------------------------
    def evaluate(self, request: EvalRequest) -> EvalResult:
        name = request.stream
        fn = self.streams.get(name)
        if fn is None:
            raise StreamBroken(f"stream {name!r} is not in STREAMS of domain package {self.package.name!r}")
        kw = self._context(name, request)
        try:
            with deadline(self.package.timeout_s):
                if request.verify is not None:
                    return self._verify(fn, name, request, kw)
                if name in self.outputs and self.outputs[name] == 0:
                    return self._test(fn, name, request, kw)
                return self._generate(fn, name, request, kw)
        except Failure as failure:
            return EvalResult(
                ok=False,
                reason=f"{name}: {failure.reason}",
                blockers=failure.blockers,
                certain=failure.certain,
            )
        except DeadlineExceeded:
            raise StreamBroken(
                f"stream {name!r} of domain package {self.package.name!r} did not return within "
                f"{self.package.timeout_s:g} s on {_short(request.inputs)} (the package's EVAL_TIMEOUT_S: "
                "a stream that may take longer sets a larger one)"
            ) from None

    def _context(self, name: str, request: EvalRequest) -> dict[str, Any]:
        accepted = self._accepts[name]
        kw: dict[str, Any] = {}
        if "fluents" in accepted:
            wanted = set(self.fluents.get(name, ()))
            facts = (request.state or {}).get("facts", []) if isinstance(request.state, dict) else []
            kw["fluents"] = [self._inputs(tuple(f)) for f in facts if f and f[0] in wanted]
        if "world" in accepted:
            kw["world"] = self.world
        if "state" in accepted:
            kw["state"] = request.state
        if "seed" in accepted:
            kw["seed"] = request.seed
        if "samples" in accepted:
            kw["samples"] = request.samples
        return kw

    def _inputs(self, values: tuple[Any, ...]) -> tuple[Any, ...]:
        return tuple(as_arrays(v) for v in values) if self.package.numpy else values

    def _call(self, fn: Any, name: str, request: EvalRequest, kw: dict[str, Any]) -> Any:
        try:
            return fn(*self._inputs(request.inputs), **kw)
        except Failure:
            raise
        except Exception as exc:
            raise StreamBroken(_broken(self.package.name, name, request.inputs, exc, self.values)) from exc

    def _test(self, fn: Any, name: str, request: EvalRequest, kw: dict[str, Any]) -> EvalResult:
        with seeded(request.instance_seed):
            answer = self._call(fn, name, request, kw)
        if not isinstance(answer, bool) and type(answer).__name__ != "bool_":
            raise StreamBroken(
                f"test stream {name!r} of {self.package.name!r} returned {type(answer).__name__}; a "
                "test (no :outputs) returns True or False (or wrap it with from_test)"
            )
        if answer:
            return EvalResult(ok=True, outputs=[[]], exhausted=True)  # a test has one answer
        # a test of a stream without :fluents is a function of its inputs: false now, false forever
        return EvalResult(
            ok=False,
            reason=f"{name} is false for {_short(request.inputs)}",
            certain=not self.fluents.get(name),
            exhausted=True,
        )

    def _verify(self, fn: Any, name: str, request: EvalRequest, kw: dict[str, Any]) -> EvalResult:
        outputs = list(request.verify or ())
        if not self.fluents.get(name):  # a function of its inputs: what it gave holds in every state
            return EvalResult(ok=True, outputs=[outputs])
        if "verify" not in _verify_keyword(fn):
            return EvalResult(
                ok=False,
                reason=f"{name} cannot re-check an output in a changed state (give its "
                "function a verify= parameter to allow reusing it)",
            )
        answer = self._call(fn, name, request, {**kw, "verify": tuple(outputs)})
        if answer:
            return EvalResult(ok=True, outputs=[outputs])
        return EvalResult(ok=False, reason=f"{name}: its earlier output no longer holds")

    def _generate(self, fn: Any, name: str, request: EvalRequest, kw: dict[str, Any]) -> EvalResult:
        want = max(1, request.samples)
        ended: int | None = None
        if "seed" in kw:  # seeded by the request itself: a fresh call per request
            items = list(islice(self._iterate(fn, name, request, kw), want))
            ended = None if items else 0
        else:
            items, ended = self._items(fn, name, request, kw, want)
        outputs, cost = [], 0.0
        for item in items:
            if item is None:  # PDDLStream's "no output at this sample"
                continue
            values, c = self._checked(name, item)
            outputs.append(values)
            cost = max(cost, c)
        if not outputs:
            return self._nothing(fn, name, request, ended)
        # ``ended``: the generator has ended (a function of its inputs yields one): no later sample exists
        return EvalResult(ok=True, outputs=outputs, cost=cost, exhausted=ended is not None)

    def _nothing(self, fn: Any, name: str, request: EvalRequest, ended: int | None) -> EvalResult:
        """The failure of a sample without output; a generator that has ended says so, and a decision that
        keeps asking it for new samples is pointed to DECISIONS."""
        first = request.index == 0 and not self.fluents.get(name)
        if ended is None or (ended == 0 and request.index == 0):
            return EvalResult(
                ok=False,
                reason=f"{name} produced nothing for {_short(request.inputs)}"
                + ("" if request.index == 0 else f" at sample {request.index}"),
                certain=first and ended == 0,
                exhausted=ended is not None,
            )
        reason = f"{name} has no output past its first {ended} for {_short(request.inputs)}"
        kind = self.decisions.get(name)
        if kind == "continuous":
            reason += (
                f": a continuous decision asks it for new samples again and again; if its outputs are all "
                f"it has, make it DECISIONS[{name!r}] = 'discrete' (or a transition: from_fn for one "
                "output)"
            )
        return EvalResult(ok=False, reason=reason, certain=False, exhausted=True)

    def _iterate(self, fn: Any, name: str, request: EvalRequest, kw: dict[str, Any]) -> Iterator[Any]:
        result = self._call(fn, name, request, kw)
        if result is None:
            return iter(())
        try:
            return iter(result)
        except TypeError:
            raise StreamBroken(
                f"stream {name!r} of {self.package.name!r} returned {type(result).__name__}; a stream "
                "with :outputs returns an iterable of output tuples (a generator is fine; or wrap a "
                "function of one output tuple with from_fn)"
            ) from None

    def _items(
        self, fn: Any, name: str, request: EvalRequest, kw: dict[str, Any], want: int
    ) -> tuple[list[Any], int | None]:
        """Items ``index .. index + want`` of the stream instance's generator, resuming a live one; and how
        many items the generator had in all if it has ended."""
        key = (name, json.dumps(request.inputs, sort_keys=True, default=repr), request.instance_seed)
        with self._lock:
            live = self._live.pop(key, None)
            if live is None or live.pos > request.index:
                with seeded(request.instance_seed):
                    gen = self._iterate(fn, name, request, kw)
                    live = _Live(gen, random.getstate(), _np_state())
            out: list[Any] = []
            while live.ended is None and live.pos < request.index + want:
                item = self._next(live, name, request)
                if item is _END:
                    live.ended = live.pos
                    break
                if live.pos >= request.index:
                    out.append(item)
                live.pos += 1
            if live.ended is None and getattr(fn, "finite", False):
                # from_fn / from_list_fn: the whole output came with the first call, so whether it has more
                # costs nothing to know, and the search then never asks for a sample it does not have
                item = self._next(live, name, request)
                if item is _END:
                    live.ended = live.pos
                else:
                    live.gen = itertools.chain([item], live.gen)
            self._live[key] = live
            while len(self._live) > MAX_LIVE:
                self._live.popitem(last=False)
            return out, live.ended

    def _next(self, live: _Live, name: str, request: EvalRequest) -> Any:
        np = sys.modules.get("numpy")
        saved = random.getstate(), (np.random.get_state() if np is not None else None)
        random.setstate(live.py_state)
        if np is not None and live.np_state is not None:
            np.random.set_state(live.np_state)
        try:
            return next(live.gen, _END)
        except Failure:
            raise
        except Exception as exc:
            raise StreamBroken(_broken(self.package.name, name, request.inputs, exc, self.values)) from exc
        finally:
            live.py_state, live.np_state = random.getstate(), _np_state()
            random.setstate(saved[0])
            if np is not None and saved[1] is not None:
                np.random.set_state(saved[1])

    def _checked(self, name: str, item: Any) -> tuple[list[Any], float]:
        cost = 0.0
        if isinstance(item, Output):
            item, cost = item.values, float(item.cost)
        elif isinstance(item, tuple) and hasattr(item, "cost"):  # domains.pddlstream.Output
            cost = float(item.cost)
        expected = self.outputs.get(name)
        if not isinstance(item, tuple | list):
            raise StreamBroken(
                f"stream {name!r} of {self.package.name!r} yielded {_show(item)}; yield a tuple of its "
                f"{expected} output value(s), e.g. ({_show(item)},)"
            )
        if expected is not None and len(item) != expected:
            raise StreamBroken(
                f"stream {name!r} of {self.package.name!r} yielded {len(item)} value(s); its :outputs "
                f"declare {expected}"
            )
        values = [jsonable(v) for v in item]
        try:
            json.dumps(values, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise StreamBroken(
                f"stream {name!r} of {self.package.name!r} yielded a value that is not JSON ({exc}); "
                "outputs travel between processes as JSON"
            ) from None
        return values, cost


_END = object()


def _np_state() -> Any:
    np = sys.modules.get("numpy")
    return np.random.get_state() if np is not None else None


def _verify_keyword(fn: Any) -> frozenset[str]:
    import inspect

    from domains.package import inner

    try:
        params = inspect.signature(inner(fn)).parameters
    except (TypeError, ValueError):
        return frozenset()
    return frozenset(p for p in params if p == "verify")


def _show(value: Any, limit: int = 80) -> str:
    """A value as Python would write it (a numpy array as ``array([...])``), shortened."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _short(value: Any, limit: int = 80) -> str:
    text = json.dumps(value, default=repr) if not isinstance(value, str) else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _broken(
    package: str, stream: str, inputs: Any, exc: BaseException, values: dict[str, Any] | None = None
) -> str:
    """The message of a stream that raised: where, on which inputs, and which problem objects those are
    (a wrong value in the problem is then found by its name)."""
    where = ""
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    if tb is not None:
        where = f" ({tb.tb_frame.f_code.co_filename}:{tb.tb_lineno})"
    return (
        f"stream {stream!r} of domain package {package!r} raised {type(exc).__name__}: "
        f"{exc}{where} on {_short(inputs)}{_objects_of(inputs, values or {})}"
    )


def _objects_of(inputs: Any, values: dict[str, Any]) -> str:
    """' (the values of objects pa, red)': the problem objects whose values are among ``inputs``."""
    names = []
    for value in inputs if isinstance(inputs, list | tuple) else ():
        named = next((o for o, v in values.items() if jsonable(v) == jsonable(value)), None)
        if named is not None and named not in names:
            names.append(named)
    if not names:
        return ""
    return f" (the values of problem object{'s' if len(names) > 1 else ''} {', '.join(names)}: check them)"


class PackageBackend:
    """The worker backend of the ``package`` family (domains/backends.py)."""

    def build_world(self, scene: dict[str, Any]) -> PackageWorld:
        try:
            return PackageWorld(scene)
        except PackageError:
            raise
        except Exception as exc:
            raise PackageError(
                f"domain package {scene.get('package')!r}: make_world failed: {type(exc).__name__}: {exc}"
            ) from exc

    def evaluate(self, world: PackageWorld, request: EvalRequest) -> EvalResult:
        start = time.perf_counter()
        result = world.evaluate(request)
        result.elapsed_s = time.perf_counter() - start
        return result

    def close_world(self, world: PackageWorld) -> None:
        world.close()
