"""A domain package's problem values checked, at submission, against the types its stream functions declare.

A stream function's parameters may carry type hints (``def sample_pose(block: dict, region: tuple[float,
float])``); the stream file's ``:domain`` says which objects reach which parameter (``(:stream sample-pose
:inputs (?b ?r) :domain (and (Block ?b) (Region ?r)) ...)``: every ``?r`` with ``(Region ?r)`` in the
problem's ``:init``). Each such object's value (its name when it has none) is checked against the hint
with pydantic's strict JSON rules (no ``"abc"`` or ``null`` for a ``float``, no ``true`` for ``1.0``), so a
wrong value is a 422 naming the object instead of a job that fails when it first runs. A parameter without
a hint, or with one pydantic cannot check, is not checked here: the evaluation's own error then names the
objects whose values it was given (domains.package_eval).
"""

from __future__ import annotations

import inspect
import json
import typing
from collections.abc import Iterable, Mapping
from functools import lru_cache
from typing import TYPE_CHECKING, Any

from domains.package import DomainPackage, PackageError, inner

if TYPE_CHECKING:
    from pydantic import TypeAdapter


class ValueProblems(PackageError):
    """Problem values that do not fit the stream parameters they reach; ``problems``: object -> message."""

    def __init__(self, problems: dict[str, str]) -> None:
        super().__init__("; ".join(problems.values()))
        self.problems = problems


def check_values(
    package: DomainPackage,
    streams: Iterable[Any],
    init: Iterable[tuple[str, ...]],
    values: Mapping[str, Any],
    fns: Mapping[str, Any] | None = None,
) -> None:
    """Raise :class:`ValueProblems` naming every object whose value does not fit (see the module);
    ``fns``: the stream functions (default: the package's STREAMS; a STREAMS(world)'s map)."""
    problems = value_problems(package, streams, init, values, fns)
    if problems:
        raise ValueProblems(problems)


def value_problems(
    package: DomainPackage,
    streams: Iterable[Any],
    init: Iterable[tuple[str, ...]],
    values: Mapping[str, Any],
    fns: Mapping[str, Any] | None = None,
) -> dict[str, str]:
    """Object -> the message of its value's first mismatch with a stream parameter it reaches."""
    fns = package.streams if fns is None else fns
    facts: dict[str, list[tuple[str, ...]]] = {}
    for fact in init:
        facts.setdefault(str(fact[0]), []).append(tuple(str(x) for x in fact))
    problems: dict[str, str] = {}
    for stream in streams:
        fn = fns.get(stream.name)
        hints = _hints(inner(fn)) if fn is not None else ()  # a wrapped function's own hints
        for atom in stream.domain:
            for fact in facts.get(str(atom[0]), ()):
                if len(fact) != len(atom):
                    continue
                for term, obj in zip(atom[1:], fact[1:], strict=True):
                    if term not in stream.inputs or obj in problems:
                        continue
                    position = stream.inputs.index(term)
                    entry = hints[position] if position < len(hints) else None
                    if entry is None:
                        continue
                    name, hint = entry
                    value = values.get(obj, obj)
                    why = _mismatch(hint, value)
                    if why is not None:
                        given = _show(value) if obj in values else f"no value given, so its name {_show(obj)}"
                        problems[obj] = (
                            f"values of {obj!r} ({given}) is not what stream {stream.name!r} takes as "
                            f"{name!r} ({_type_name(hint)}): {why}; {obj} reaches it through "
                            f"({' '.join(fact)}) in the problem's :init"
                        )
    return problems


def _hints(fn: Any) -> tuple[tuple[str, Any] | None, ...]:
    """(name, hint) of each positional parameter of ``fn`` in order; None where it has no usable hint."""
    try:
        params = [
            p
            for p in inspect.signature(fn).parameters.values()
            if p.kind in (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        ]
        hints = typing.get_type_hints(fn)
    except Exception:  # unresolvable or absent hints: nothing to check by
        return ()
    return tuple((p.name, hints[p.name]) if _adapter(hints.get(p.name)) is not None else None for p in params)


@lru_cache(maxsize=256)
def _adapter(hint: Any) -> TypeAdapter[Any] | None:
    if hint is None or hint is Any:
        return None
    from pydantic import TypeAdapter  # only for a hint to check by: without one, no pydantic

    try:
        return TypeAdapter(hint)
    except Exception:  # a hint pydantic cannot build a check for
        return None


def _mismatch(hint: Any, value: Any) -> str | None:
    adapter = _adapter(hint)
    if adapter is None:
        return None
    from pydantic import ValidationError

    try:
        adapter.validate_json(json.dumps(value), strict=True)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()))
        return f"{where + ': ' if where else ''}{first.get('msg', 'invalid value')}"
    except (TypeError, ValueError) as exc:  # not JSON at all
        return str(exc)
    return None


def _type_name(hint: Any) -> str:
    return hint.__name__ if isinstance(hint, type) else str(hint).replace("typing.", "")


def _show(value: Any, limit: int = 60) -> str:
    text = json.dumps(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
