"""One strict JSON rule for everything a user sends (HTTP bodies, scene files).

Python's ``json`` reads ``NaN``, ``Infinity`` and ``-Infinity`` (not JSON), turns ``1e400`` into infinity,
keeps the last of two equal keys, and fails on deep nesting or a 5000-digit integer with errors that name
nothing. :func:`loads` refuses all of these with a :class:`JsonInputError` whose ``path`` is where in the
document the problem is (``["task", "scene", "bodies", 0, "pose", 1]``) and whose message quotes the value.
Number types are left to the schema, which must not coerce either (``"20"`` is not 20, ``true`` is not 1):
see :func:`describe` for quoting a value in a message.
"""

from __future__ import annotations

import json
import math
from typing import Any

MAX_DEPTH = 32  # objects and arrays inside each other; a job with a custom scene needs about 8
MAX_INT_DIGITS = 18  # beyond int64: no field takes more (Python's own limit is 4300 digits)


class JsonInputError(ValueError):
    """``path``: keys and indices to the offending value ([] for the document itself)."""

    def __init__(
        self,
        message: str,
        path: list[str | int] | None = None,
        kind: str = "json_invalid",
        document: Any = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.path = path or []
        self.kind = kind
        self.document = document  # what was parsed (refused values left as placeholders), or None


class _Bad:
    """A literal JSON allows (or Python reads) that we refuse; reported with its path after parsing."""

    __slots__ = ("kind", "message")

    def __init__(self, message: str, kind: str) -> None:
        self.message, self.kind = message, kind


def _constant(name: str) -> _Bad:
    return _Bad(
        f"{name} is not a JSON number; send a finite number (JSON has no NaN or Infinity)", "finite_number"
    )


def _float(text: str) -> float | _Bad:
    value = float(text)
    if not math.isfinite(value):
        return _Bad(
            f"the number {_clip(text)} is too large (beyond what a 64-bit float holds)", "finite_number"
        )
    return value


def _int(text: str) -> int | _Bad:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        return _Bad(
            f"an integer of {digits} digits is out of range (at most {MAX_INT_DIGITS} digits)",
            "int_too_large",
        )
    return int(text)


class _Dup(dict[str, Any]):
    """An object in which some key appeared twice (marked while parsing, reported after)."""

    duplicate: str = ""


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            dup = _Dup(out)
            dup.duplicate = key
            out = dup
        out[key] = value
    return out


def loads(data: bytes | str) -> Any:
    """Parse ``data`` strictly; raise :class:`JsonInputError` naming the place and the value."""
    if isinstance(data, bytes | bytearray):
        try:
            text = bytes(data).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise JsonInputError(
                f"the body is not UTF-8 text: byte 0x{data[exc.start]:02x} at position "
                f"{exc.start}; send JSON encoded as UTF-8"
            ) from None
    else:
        text = data
    if text.startswith("\ufeff"):
        text = text[1:]  # a byte-order mark some editors write
    try:
        value = json.loads(
            text, parse_constant=_constant, parse_float=_float, parse_int=_int, object_pairs_hook=_pairs
        )
    except json.JSONDecodeError as exc:
        raise JsonInputError(
            f"malformed JSON at character {exc.pos} (line {exc.lineno}, column {exc.colno}): {exc.msg}"
        ) from None
    except RecursionError:
        raise JsonInputError(
            f"the JSON is nested too deeply (more than {MAX_DEPTH} levels of objects and arrays)",
            kind="too_deep",
        ) from None
    _check(value)
    return value


def _check(root: Any) -> None:
    """Find the first refused value (depth first, in document order) and raise for it."""
    stack: list[tuple[Any, list[str | int]]] = [(root, [])]
    while stack:
        value, path = stack.pop()
        if isinstance(value, _Bad):
            raise JsonInputError(value.message, path, value.kind, root)
        if len(path) > MAX_DEPTH:
            raise JsonInputError(
                f"the JSON is nested too deeply (more than {MAX_DEPTH} levels of objects and arrays)",
                path[:MAX_DEPTH],
                "too_deep",
                root,
            )
        if isinstance(value, dict):
            if isinstance(value, _Dup):
                raise JsonInputError(
                    f"the key {value.duplicate!r} appears twice in one object; send it once",
                    [*path, value.duplicate],
                    "duplicate_key",
                    root,
                )
            stack.extend((v, [*path, k]) for k, v in reversed(list(value.items())))
        elif isinstance(value, list):
            stack.extend((v, [*path, i]) for i, v in reversed(list(enumerate(value))))


def describe(value: Any, limit: int = 40) -> str:
    """A value as the user wrote it in JSON, shortened: ``"20"``, ``true``, ``null``, ``1e+308``,
    ``an object``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, str):
        return json.dumps(_clip(value, limit))
    if isinstance(value, int | float):
        return _clip(repr(value), limit)
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list | tuple):
        return "an array"
    return _clip(repr(value), limit)


def _clip(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."
