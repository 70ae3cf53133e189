"""Wire format of the bus, version 2: msgpack arrays whose first element is the protocol version.

Control plane, a query to a worker's ``.../eval`` queryable (keys.worker_eval):
    [2, "hello", pool]                        -> [2, "hello", {worker, concurrency, packages, states, ...}]
Data plane, publications (no query per evaluation: a query costs the coordinator ~100 us, a publication ~3):
    pool -> worker ``.../in`` (keys.worker_in):
        [2, "batch", pool, batch, [[attempt, ITEM], ...], {state digest: state}]
        ITEM = [task, job, scene digest, stream, inputs, state digest | None, seed, samples, verify | None,
                index, instance seed]
    worker -> pool ``etamp/<dep>/pools/<pool>/out`` (keys.pool_out), as evaluations end:
        [2, "m", worker, [ENTRY, ...]], each ENTRY one of
        ["r", task, attempt, ok, outputs, cost, reason, elapsed_s, blockers, certain, exhausted]   a result
        ["e", task, attempt, code, reason]     the worker cannot evaluate this item
        ["b", batch, code, reason]             the worker cannot read the batch at all
        ["d"]                                  the worker drains: what it holds is still answered
        (a result is sent as soon as the message before it is out; results that end meanwhile share one)
    the job's scene, on a world-cache miss (keys.job_scene): [2, "scene", job, digest, scene]

A request names its world state by digest; the batch carries the state itself only when the worker does not
hold it yet (the pool mirrors each worker's state cache, services/bus/dispatcher.py), so a state travels once
per worker, not once per request. The schema is checked once per connection (the hello, which carries the
version); each message is then checked field by field with plain type tests and the hard limits (size,
lengths, counts), which costs microseconds where pydantic cost tens.

Version 1 was JSON (``{"v": 1, ...}``). Old and new never mix silently: a JSON message is read far enough
to name its version and answered in JSON an old side reads as a version mismatch, and a pool never sends
work to a worker whose hello did not speak this version (services/bus/dispatcher.py).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import msgpack

from services.planner.evaluation import EvalRequest, EvalResult

VERSION: Final = 2
MAX_MESSAGE_BYTES: Final = 16 * 1024 * 1024
MAX_NAME: Final = 200  # task, job, stream, worker names
MAX_DIGEST: Final = 128
MAX_ITEMS: Final = 4096  # evaluations in one batch
MAX_SAMPLES: Final = 1000
MAX_REASON: Final = 4000

# error codes a worker replies with
MALFORMED = "malformed"  # not this format, or fields missing / of the wrong type / over a limit
VERSION_MISMATCH = "version"
UNKNOWN_TYPE = "unknown-type"
SCENE = "scene"  # the job's scene could not be fetched or built
BACKEND = "backend"  # the backend raised (a bug in a stream implementation); the worker keeps serving
DRAINING = "draining"  # the worker is shutting down; send it elsewhere
STATE = "state"  # the worker does not hold the state the request names: send it with the state

UPGRADE_HINT = "run the same etamp version on the coordinators and the workers"


class ProtocolError(Exception):
    def __init__(self, code: str, reason: str, task: int | str | None = None) -> None:
        super().__init__(reason)
        self.code, self.reason, self.task = code, reason, task


# -- packing -----------------------------------------------------------------------------------------------
_packer_options: Final = {"use_bin_type": True}


def pack(obj: Any) -> bytes:
    """msgpack bytes; TypeError / OverflowError / ValueError for what msgpack cannot carry."""
    return msgpack.packb(obj, **_packer_options)  # type: ignore[no-any-return]


def _unpack(data: bytes) -> Any:
    if len(data) > MAX_MESSAGE_BYTES:
        raise ProtocolError(
            MALFORMED, f"message of {len(data)} bytes exceeds the {MAX_MESSAGE_BYTES}-byte limit"
        )
    if data[:1] == b"{":
        raise _legacy(data)
    try:
        return msgpack.unpackb(data)  # raw=False, strict_map_key=True: the defaults (keywords cost ~1 us)
    except (ValueError, msgpack.UnpackException, msgpack.StackError) as exc:
        raise ProtocolError(MALFORMED, f"message is not wire protocol {VERSION} (msgpack): {exc!r}") from None


def _legacy(data: bytes) -> ProtocolError:
    """A JSON message: version 1 of this protocol (or something else entirely), named as such."""
    try:
        obj = json.loads(data)
        v = obj.get("v") if isinstance(obj, dict) else None
    except ValueError:
        v = None
    if isinstance(v, int) and not isinstance(v, bool):
        return ProtocolError(
            VERSION_MISMATCH,
            f"the other side speaks wire protocol {v} (JSON; this side speaks {VERSION}): {UPGRADE_HINT}",
            task=_json_task(obj),
        )
    return ProtocolError(MALFORMED, f"message is JSON without a protocol version; this side speaks {VERSION}")


def _json_task(obj: Any) -> str | None:
    task = obj.get("task") if isinstance(obj, dict) else None
    return task if isinstance(task, str) else None


def legacy_version_error(reason: str) -> bytes:
    """The error a version-1 (JSON) peer can read: it sees ``"v": 2`` and reports a version mismatch."""
    return json.dumps({"v": VERSION, "type": "error", "code": VERSION_MISMATCH, "reason": reason}).encode()


def _header(msg: Any, what: str) -> str:
    """Check ``[VERSION, kind, ...]`` and return the kind."""
    if type(msg) is not list or len(msg) < 2:
        raise ProtocolError(MALFORMED, f"{what} must be an array [version, type, ...]")
    v, kind = msg[0], msg[1]
    if v != VERSION or type(v) is not int:
        raise ProtocolError(
            VERSION_MISMATCH,
            f"the other side speaks wire protocol {v!r} (this side speaks {VERSION}): {UPGRADE_HINT}",
        )
    if type(kind) is not str:
        raise ProtocolError(MALFORMED, f"{what} type must be a string, got {type(kind).__name__}")
    return kind


def _fields(msg: list[Any], n: int, kind: str) -> list[Any]:
    if len(msg) != n:
        raise ProtocolError(MALFORMED, f"a {kind!r} message has {n} fields, got {len(msg)}")
    return msg


def _name(value: Any, what: str, limit: int = MAX_NAME) -> str:
    if type(value) is not str or not 0 < len(value) <= limit:
        raise ProtocolError(MALFORMED, f"{what} must be a string of 1-{limit} characters, got {_show(value)}")
    return value


def _int(value: Any, what: str, lo: int = 0, hi: int | None = None) -> int:
    if type(value) is not int or value < lo or (hi is not None and value > hi):
        span = f"{lo}..{hi}" if hi is not None else f">= {lo}"
        raise ProtocolError(MALFORMED, f"{what} must be an integer {span}, got {_show(value)}")
    return value


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


# -- control plane: hello ----------------------------------------------------------------------------------
def hello_request(pool: str) -> bytes:
    return pack([VERSION, "hello", pool])


@dataclass(frozen=True, slots=True)
class Hello:
    pool: str


def hello_reply(info: dict[str, Any]) -> bytes:
    return pack([VERSION, "hello", info])


@dataclass(frozen=True, slots=True)
class HelloInfo:
    """A worker's hello: checked once per connection (the rest of the session trusts its shape)."""

    worker: str
    concurrency: int
    packages: tuple[str, ...]
    states: int  # how many world states it caches (the pool mirrors that cache)
    info: dict[str, Any]


def decode_hello_reply(data: bytes) -> HelloInfo:
    msg = _unpack(data)
    kind = _header(msg, "hello reply")
    if kind == "error":
        code, reason = (msg[2], msg[3]) if len(msg) == 4 else (MALFORMED, "error reply")
        raise ProtocolError(str(code), str(reason))
    if kind != "hello":
        raise ProtocolError(UNKNOWN_TYPE, f"expected a hello reply, got {kind!r}")
    info = _fields(msg, 3, kind)[2]
    if type(info) is not dict:
        raise ProtocolError(MALFORMED, "a hello reply carries a map")
    packages = info.get("packages", [])
    if type(packages) is not list or not all(type(p) is str for p in packages):
        raise ProtocolError(MALFORMED, "hello: packages must be a list of names")
    return HelloInfo(
        worker=_name(info.get("worker"), "hello: worker"),
        concurrency=_int(info.get("concurrency"), "hello: concurrency", 1, 100_000),
        packages=tuple(packages),
        states=_int(info.get("states", 0), "hello: states", 0, 1_000_000),
        info=info,
    )


def error_reply(code: str, reason: str) -> bytes:
    """A worker's answer to a control query it cannot serve (msgpack peers)."""
    return pack([VERSION, "error", code, reason])


def decode_control(data: bytes) -> Hello:
    """A query a worker's ``.../eval`` queryable received; raise ProtocolError saying what is wrong."""
    msg = _unpack(data)
    kind = _header(msg, "request")
    if kind != "hello":
        raise ProtocolError(UNKNOWN_TYPE, f"unknown control request {kind!r}: expected 'hello'")
    return Hello(_name(_fields(msg, 3, kind)[2], "hello: pool"))


# -- data plane: batches -----------------------------------------------------------------------------------
def eval_item(tid: int, job: str, digest: str, request: EvalRequest, state_ref: str | None) -> bytes:
    """One evaluation, packed once on the caller's thread; batches are concatenations of these."""
    verify = None if request.verify is None else list(request.verify)
    return pack(
        [
            tid,
            job,
            digest,
            request.stream,
            list(request.inputs),
            state_ref,
            request.seed,
            request.samples,
            verify,
            request.index,
            request.instance_seed,
        ]
    )


def _array_header(n: int) -> bytes:
    if n < 16:
        return bytes((0x90 | n,))
    if n < 1 << 16:
        return b"\xdc" + n.to_bytes(2, "big")
    return b"\xdd" + n.to_bytes(4, "big")


def _map_header(n: int) -> bytes:
    if n < 16:
        return bytes((0x80 | n,))
    if n < 1 << 16:
        return b"\xde" + n.to_bytes(2, "big")
    return b"\xdf" + n.to_bytes(4, "big")


_ITEM_PAIR: Final = b"\x92"  # [attempt, ITEM]
_SMALL: Final = tuple(bytes((i,)) for i in range(128))  # msgpack's positive fixints


def _uint(n: int) -> bytes:
    return _SMALL[n] if 0 <= n < 128 else pack(n)


def batch_prefix(pool: str) -> bytes:
    """The bytes every batch of one pool starts with (packed once per pool)."""
    return b"\x96" + pack(VERSION) + pack("batch") + pack(pool)


def batch_message(
    prefix: bytes, bid: int, items: Sequence[tuple[int, int, bytes]], states: Sequence[tuple[str, bytes]]
) -> bytes:
    """``prefix``: :func:`batch_prefix`; ``items``: (task, attempt, packed item); ``states``: (digest, packed
    state) the worker does not hold yet. Built by concatenation: nothing is packed twice."""
    parts = [prefix, _uint(bid), _array_header(len(items))]
    for _tid, attempt, item in items:
        parts += (_ITEM_PAIR, _uint(attempt), item)
    parts.append(_map_header(len(states)))
    for digest, blob in states:
        parts += (pack(digest), blob)
    return b"".join(parts)


@dataclass(slots=True)
class EvalItem:
    tid: int
    attempt: int
    job: str
    digest: str
    stream: str
    inputs: tuple[Any, ...]
    state_ref: str | None
    seed: int
    samples: int
    verify: tuple[Any, ...] | None
    index: int
    instance_seed: int

    def to_request(self, state: Any) -> EvalRequest:
        return EvalRequest(
            stream=self.stream,
            inputs=self.inputs,
            state=state,
            seed=self.seed,
            samples=self.samples,
            verify=self.verify,
            index=self.index,
            instance_seed=self.instance_seed,
            state_digest=self.state_ref,
        )


@dataclass(frozen=True, slots=True)
class BadItem:
    """An item of a batch that breaks the schema: answered with an error, the rest of the batch served."""

    tid: int
    attempt: int
    code: str
    reason: str


@dataclass(slots=True)
class Batch:
    pool: str
    bid: int
    items: list[EvalItem]
    states: dict[str, Any]
    bad: list[BadItem]


@dataclass(frozen=True, slots=True)
class BatchHeader:
    """What a worker could read of a batch it cannot decode whole: where to say so."""

    pool: str
    bid: int


def peek_batch(data: bytes) -> BatchHeader | None:
    """The pool and batch id of a message, if it is a batch of this version at all."""
    try:
        unpacker = msgpack.Unpacker(raw=False, max_buffer_size=MAX_MESSAGE_BYTES)
        unpacker.feed(data[:4096])
        n = unpacker.read_array_header()
        v, kind, pool, bid = (unpacker.unpack() for _ in range(4))
    except Exception:
        return None
    if n != 6 or v != VERSION or kind != "batch" or type(pool) is not str or type(bid) is not int:
        return None
    return BatchHeader(pool, bid)


def decode_batch(data: bytes) -> Batch:
    """A batch a worker received; ProtocolError says what is wrong (``task`` set when one item is)."""
    msg = _unpack(data)
    kind = _header(msg, "message")
    if kind != "batch":
        raise ProtocolError(
            UNKNOWN_TYPE, f"unknown message type {kind!r} on a worker's inbox: expected 'batch'"
        )
    _, _, pool, bid, raw_items, states = _fields(msg, 6, kind)
    pool = _name(pool, "batch: pool")
    bid = _int(bid, "batch: id")
    if type(raw_items) is not list or not 0 < len(raw_items) <= MAX_ITEMS:
        raise ProtocolError(MALFORMED, f"batch: items must be a list of 1-{MAX_ITEMS} evaluations")
    if type(states) is not dict or (
        states and not all(type(d) is str and len(d) <= MAX_DIGEST for d in states)
    ):
        raise ProtocolError(MALFORMED, "batch: states must map digests to states")
    items: list[EvalItem] = []
    bad: list[BadItem] = []
    for raw in raw_items:
        if type(raw) is not list or len(raw) != 2 or type(raw[1]) is not list or len(raw[1]) != 11:
            raise ProtocolError(MALFORMED, "batch: each item is [attempt, [11 fields]]")
        attempt, tid = raw[0], raw[1][0]
        try:
            items.append(_item(attempt, raw[1]))
        except ProtocolError as exc:
            if type(tid) is not int or type(attempt) is not int:
                raise  # nothing to answer it by: the whole batch is unreadable
            bad.append(BadItem(tid, attempt, exc.code, exc.reason))
    return Batch(pool, bid, items, states, bad)


_MIN_SEED: Final = -(1 << 63)


def _item(attempt: Any, fields: list[Any]) -> EvalItem:
    tid, job, digest, stream, inputs, state_ref, seed, samples, verify, index, instance_seed = fields
    if (  # the common case in one expression; what fails is diagnosed field by field below
        type(tid) is int
        and tid >= 0
        and type(attempt) is int
        and attempt >= 0
        and type(job) is str
        and 0 < len(job) <= MAX_NAME
        and type(digest) is str
        and 0 < len(digest) <= MAX_DIGEST
        and type(stream) is str
        and 0 < len(stream) <= MAX_NAME
        and type(inputs) is list
        and (state_ref is None or (type(state_ref) is str and 0 < len(state_ref) <= MAX_DIGEST))
        and type(seed) is int
        and type(samples) is int
        and 1 <= samples <= MAX_SAMPLES
        and (verify is None or type(verify) is list)
        and type(index) is int
        and index >= 0
        and type(instance_seed) is int
        and instance_seed >= _MIN_SEED
    ):
        return EvalItem(
            tid,
            attempt,
            job,
            digest,
            stream,
            tuple(inputs),
            state_ref,
            seed,
            samples,
            None if verify is None else tuple(verify),
            index,
            instance_seed,
        )
    task = tid if type(tid) is int else None
    try:
        if type(inputs) is not list:
            raise ProtocolError(MALFORMED, f"inputs must be a list, got {_show(inputs)}")
        if verify is not None and type(verify) is not list:
            raise ProtocolError(MALFORMED, f"verify must be a list or nil, got {_show(verify)}")
        if state_ref is not None:
            _name(state_ref, "state digest", MAX_DIGEST)
        if type(seed) is not int:
            raise ProtocolError(MALFORMED, f"seed must be an integer, got {_show(seed)}")
        return EvalItem(
            tid=_int(tid, "task"),
            attempt=_int(attempt, "attempt"),
            job=_name(job, "job"),
            digest=_name(digest, "scene digest", MAX_DIGEST),
            stream=_name(stream, "stream"),
            inputs=tuple(inputs),
            state_ref=state_ref,
            seed=seed,
            samples=_int(samples, "samples", 1, MAX_SAMPLES),
            verify=None if verify is None else tuple(verify),
            index=_int(index, "index"),
            instance_seed=_int(instance_seed, "instance seed", _MIN_SEED),
        )
    except ProtocolError as exc:
        raise ProtocolError(exc.code, f"invalid evaluation: {exc.reason}", task=task) from None


# -- data plane: what workers send back --------------------------------------------------------------------
def result_entry(tid: int, attempt: int, result: EvalResult) -> bytes:
    """One result, packed on the evaluating thread; ValueError for outputs msgpack cannot carry or that are
    not finite numbers (NaN, infinity)."""
    if not _finite(result.outputs) or not math.isfinite(result.cost):
        raise ValueError("outputs and cost must be finite numbers (no NaN or infinity)")
    try:
        return pack(
            [
                "r",
                tid,
                attempt,
                result.ok,
                result.outputs,
                result.cost,
                result.reason,
                result.elapsed_s,
                list(result.blockers),
                result.certain,
                result.exhausted,
            ]
        )
    except (TypeError, OverflowError) as exc:
        raise ValueError(f"not a value the bus can carry: {exc}") from None


def _finite(value: Any) -> bool:
    """No NaN or infinity anywhere in a nest of lists (what JSON refused before); fast for the common case."""
    stack = [value]
    while stack:
        v = stack.pop()
        t = type(v)
        if t is float:
            if v - v != 0.0:  # NaN and +-inf
                return False
        elif t is list or t is tuple:
            stack.extend(v)
        elif t is dict:
            stack.extend(v.values())
    return True


def item_error(tid: int, attempt: int, code: str, reason: str) -> bytes:
    """The worker cannot evaluate this item."""
    return pack(["e", tid, attempt, code, reason[:MAX_REASON]])


def batch_error(bid: int, code: str, reason: str) -> bytes:
    """The worker cannot read the batch at all."""
    return pack(["b", bid, code, reason[:MAX_REASON]])


DRAINING_ENTRY: Final = pack(["d"])  # the worker drains: what it holds is still answered


def replies_prefix(wid: str) -> bytes:
    """The bytes every message of one worker starts with (packed once per worker)."""
    return b"".join([b"\x94", _SMALL[VERSION], pack("m"), pack(wid)])


def replies_message(wid: str, entries: Sequence[bytes], prefix: bytes | None = None) -> bytes:
    """What a worker sends a pool: ``[2, "m", worker, [entry, ...]]``, the entries that ended since its last
    message (each one is sent as soon as the previous message is out: nothing waits to be grouped);
    ``prefix``: :func:`replies_prefix` of ``wid``, when the caller keeps it."""
    head = replies_prefix(wid) if prefix is None else prefix
    if len(entries) == 1:
        return b"".join((head, b"\x91", entries[0]))  # a one-entry array
    return b"".join([head, _array_header(len(entries)), *entries])


@dataclass(frozen=True, slots=True)
class ResultMsg:
    wid: str
    tid: int
    attempt: int
    result: EvalResult


@dataclass(frozen=True, slots=True)
class ItemError:
    wid: str
    tid: int
    attempt: int
    code: str
    reason: str


@dataclass(frozen=True, slots=True)
class BatchError:
    wid: str
    bid: int
    code: str
    reason: str


@dataclass(frozen=True, slots=True)
class Draining:
    wid: str


Reply = ResultMsg | ItemError | BatchError | Draining
_NUMBER: Final = (float, int)


def decode_replies(data: bytes) -> list[Reply]:
    """A message on the pool's ``out`` key: every entry of it (an entry that is malformed raises, naming its
    task where it can)."""
    msg = _unpack(data)
    kind = _header(msg, "reply")
    if kind != "m":
        raise ProtocolError(UNKNOWN_TYPE, f"unknown reply type {kind!r}")
    _, _, wid, entries = _fields(msg, 4, kind)
    wid = _name(wid, "worker")
    if type(entries) is not list:
        raise ProtocolError(MALFORMED, "a reply carries a list of entries")
    return [_entry(wid, e) for e in entries]


def _entry(wid: str, e: Any) -> Reply:
    if type(e) is not list or not e:
        raise ProtocolError(MALFORMED, "a reply entry is a non-empty array")
    kind = e[0]
    if kind == "r" and len(e) == 11:
        _, tid, attempt, ok, outputs, cost, reason, elapsed, blockers, certain, exhausted = e
        if (
            type(tid) is not int
            or type(attempt) is not int
            or type(ok) is not bool
            or type(outputs) is not list
            or type(cost) not in _NUMBER
            or (reason is not None and type(reason) is not str)
            or type(elapsed) not in _NUMBER
            or type(blockers) is not list
            or type(certain) is not bool
            or type(exhausted) is not bool
        ):
            raise ProtocolError(MALFORMED, "a result has fields of the wrong type", task=tid)
        for o in outputs:
            if type(o) is not list:
                raise ProtocolError(MALFORMED, "a result's outputs are lists of values", task=tid)
        for b in blockers:
            if type(b) is not str:
                raise ProtocolError(MALFORMED, "a result's blockers are names", task=tid)
        return ResultMsg(
            wid,
            tid,
            attempt,
            EvalResult(ok, outputs, cost, reason, elapsed, wid, blockers, certain, exhausted),
        )
    if kind == "e" and len(e) == 5:
        _, tid, attempt, code, reason = e
        return ItemError(wid, _int(tid, "task"), _int(attempt, "attempt"), _name(code, "code"), str(reason))
    if kind == "b" and len(e) == 4:
        _, bid, code, reason = e
        return BatchError(wid, _int(bid, "batch"), _name(code, "code"), str(reason))
    if kind == "d" and len(e) == 1:
        return Draining(wid)
    raise ProtocolError(MALFORMED, f"unknown reply entry {_show(e)}")


# -- the job's scene ---------------------------------------------------------------------------------------
def scene_digest(scene: dict[str, Any]) -> str:
    """A stable digest of a scene (canonical JSON), so a cached world is never used for another scene."""
    blob = json.dumps(scene, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    return hashlib.sha256(blob).hexdigest()[:32]


def scene_message(job: str, digest: str, scene: dict[str, Any]) -> bytes:
    return pack([VERSION, "scene", job, digest, scene])


def decode_scene(data: bytes) -> tuple[str, str, dict[str, Any]]:
    msg = _unpack(data)
    kind = _header(msg, "scene reply")
    if kind != "scene":
        raise ProtocolError(UNKNOWN_TYPE, f"expected a scene reply, got {kind!r}")
    _, _, job, digest, scene = _fields(msg, 5, kind)
    if type(scene) is not dict:
        raise ProtocolError(MALFORMED, "a scene reply carries a map")
    return _name(job, "job"), _name(digest, "digest", MAX_DIGEST), scene


def state_digest(blob: bytes) -> str:
    """The content address of a packed state the caller gave no digest for."""
    return "m" + hashlib.blake2b(blob, digest_size=12).hexdigest()
