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

import json
import random
import threading
import time
from collections import OrderedDict
from collections.abc import Iterator
from itertools import islice
from typing import Any

import numpy as np

from domains.package import DomainPackage, Failure, Output, PackageError, load
from services.planner.evaluation import EvalRequest, EvalResult, EvaluatorUnavailable

MAX_LIVE = 512  # live generators kept per world (least recently used go first)


class StreamBroken(EvaluatorUnavailable):
    """A package's stream broke its contract; the message names the stream and says what it did."""


class _Live:
    """A generator in progress with its own random states."""

    __slots__ = ("gen", "np_state", "pos", "py_state")

    def __init__(self, gen: Iterator[Any], py_state: Any, np_state: Any) -> None:
        self.gen, self.py_state, self.np_state, self.pos = gen, py_state, np_state, 0


class PackageWorld:
    """One job's package evaluation state on one worker thread."""

    def __init__(self, scene: dict[str, Any]) -> None:
        from services.planner.pddl.reader import parse_stream_file

        self.package: DomainPackage = load(str(scene.get("package")))
        self.values: dict[str, Any] = {str(k).lower(): v for k, v in (scene.get("values") or {}).items()}
        parsed = parse_stream_file(self.package.stream_text, str(self.package.stream_pddl))
        self.outputs = {s.name: len(s.outputs) for s in parsed.streams}
        self.fluents = {s.name: s.fluents for s in parsed.streams}
        make = self.package.hook("make_world")
        self.world = make(self.values) if make is not None else None
        self._live: OrderedDict[tuple[Any, ...], _Live] = OrderedDict()
        self._lock = threading.Lock()
        self._accepts = {name: self.package.keywords(name) for name in self.package.streams}  # inspect once

    def close(self) -> None:
        close = self.package.hook("close_world")
        if close is not None and self.world is not None:
            close(self.world)

    # ---- one request ---------------------------------------------------------------------------------
    def evaluate(self, request: EvalRequest) -> EvalResult:
        name = request.stream
        fn = self.package.streams.get(name)
        if fn is None:
            raise StreamBroken(f"stream {name!r} is not in STREAMS of domain package {self.package.name!r}")
        kw = self._context(name, request)
        try:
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

    def _context(self, name: str, request: EvalRequest) -> dict[str, Any]:
        accepted = self._accepts[name]
        kw: dict[str, Any] = {}
        if "fluents" in accepted:
            wanted = set(self.fluents.get(name, ()))
            facts = (request.state or {}).get("facts", []) if isinstance(request.state, dict) else []
            kw["fluents"] = [tuple(f) for f in facts if f and f[0] in wanted]
        if "world" in accepted:
            kw["world"] = self.world
        if "state" in accepted:
            kw["state"] = request.state
        if "seed" in accepted:
            kw["seed"] = request.seed
        if "samples" in accepted:
            kw["samples"] = request.samples
        return kw

    def _call(self, fn: Any, name: str, request: EvalRequest, kw: dict[str, Any]) -> Any:
        try:
            return fn(*request.inputs, **kw)
        except Failure:
            raise
        except Exception as exc:
            raise StreamBroken(_broken(self.package.name, name, request.inputs, exc, self.values)) from exc

    def _test(self, fn: Any, name: str, request: EvalRequest, kw: dict[str, Any]) -> EvalResult:
        with _seeded(request.instance_seed):
            answer = self._call(fn, name, request, kw)
        if not isinstance(answer, bool | np.bool_):
            raise StreamBroken(
                f"test stream {name!r} of {self.package.name!r} returned {type(answer).__name__}; a "
                "test (no :outputs) returns True or False"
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
        fresh_call = "seed" in kw  # seeded by the request itself: a fresh call per request, never "ended"
        if fresh_call:
            items = list(islice(self._iterate(fn, name, request, kw), want))
        else:
            items = self._items(fn, name, request, kw, want)
        if not items:
            first = request.index == 0 and not self.fluents.get(name)
            return EvalResult(
                ok=False,
                reason=f"{name} produced nothing for {_short(request.inputs)}"
                + ("" if first else f" past sample {request.index}"),
                certain=first,
                exhausted=not fresh_call,
            )
        outputs, cost = [], 0.0
        for item in items:
            values, c = self._checked(name, item)
            outputs.append(values)
            cost = max(cost, c)
        # fewer items than asked for: the generator ended (a function of its inputs yields one)
        return EvalResult(ok=True, outputs=outputs, cost=cost, exhausted=not fresh_call and len(items) < want)

    def _iterate(self, fn: Any, name: str, request: EvalRequest, kw: dict[str, Any]) -> Iterator[Any]:
        result = self._call(fn, name, request, kw)
        if result is None:
            return iter(())
        try:
            return iter(result)
        except TypeError:
            raise StreamBroken(
                f"stream {name!r} of {self.package.name!r} returned {type(result).__name__}; a stream "
                "with :outputs returns an iterable of output tuples (a generator is fine)"
            ) from None

    def _items(self, fn: Any, name: str, request: EvalRequest, kw: dict[str, Any], want: int) -> list[Any]:
        """Items ``index .. index + want`` of the stream instance's generator, resuming a live one."""
        key = (name, json.dumps(request.inputs, sort_keys=True, default=repr), request.instance_seed)
        with self._lock:
            live = self._live.pop(key, None)
            if live is None or live.pos > request.index:
                with _seeded(request.instance_seed):
                    gen = self._iterate(fn, name, request, kw)
                    live = _Live(gen, random.getstate(), np.random.get_state())
            out: list[Any] = []
            while live.pos < request.index + want:
                item = self._next(live, name, request)
                if item is _END:
                    break
                if live.pos >= request.index:
                    out.append(item)
                live.pos += 1
            self._live[key] = live
            while len(self._live) > MAX_LIVE:
                self._live.popitem(last=False)
            return out

    def _next(self, live: _Live, name: str, request: EvalRequest) -> Any:
        saved = random.getstate(), np.random.get_state()
        random.setstate(live.py_state)
        np.random.set_state(live.np_state)
        try:
            return next(live.gen, _END)
        except Failure:
            raise
        except Exception as exc:
            raise StreamBroken(_broken(self.package.name, name, request.inputs, exc, self.values)) from exc
        finally:
            live.py_state, live.np_state = random.getstate(), np.random.get_state()
            random.setstate(saved[0])
            np.random.set_state(saved[1])

    def _checked(self, name: str, item: Any) -> tuple[list[Any], float]:
        cost = 0.0
        if isinstance(item, Output):
            item, cost = item.values, float(item.cost)
        expected = self.outputs.get(name)
        if not isinstance(item, tuple | list):
            raise StreamBroken(
                f"stream {name!r} of {self.package.name!r} yielded {_short(item)}; yield a tuple of its "
                f"{expected} output value(s), e.g. ({_short(item)},)"
            )
        if expected is not None and len(item) != expected:
            raise StreamBroken(
                f"stream {name!r} of {self.package.name!r} yielded {len(item)} value(s); its :outputs "
                f"declare {expected}"
            )
        values = [_jsonable(v) for v in item]
        try:
            json.dumps(values, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise StreamBroken(
                f"stream {name!r} of {self.package.name!r} yielded a value that is not JSON ({exc}); "
                "outputs travel between processes as JSON"
            ) from None
        return values, cost


_END = object()


class _seeded:
    """Python's and numpy's global generators set from ``seed`` inside, restored after."""

    def __init__(self, seed: int) -> None:
        self.seed = int(seed) % (2**32)

    def __enter__(self) -> None:
        self.saved = random.getstate(), np.random.get_state()
        random.seed(self.seed)
        np.random.seed(self.seed)

    def __exit__(self, *exc: object) -> None:
        random.setstate(self.saved[0])
        np.random.set_state(self.saved[1])


def _verify_keyword(fn: Any) -> frozenset[str]:
    import inspect

    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return frozenset()
    return frozenset(p for p in params if p == "verify")


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    return value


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
        named = next((o for o, v in values.items() if _jsonable(v) == _jsonable(value)), None)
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
