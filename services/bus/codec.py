"""Wire format of the bus: compact JSON messages with a protocol version, validated on arrival.

Requests (coordinator -> worker ``.../eval``):
    {"v":1,"type":"hello"}                                   -> hello reply (worker id, concurrency, ...)
    {"v":1,"type":"eval","task":..,"job":..,"digest":..,"stream":..,"inputs":[..],"state":..,"seed":..,"samples":..,
     "verify"?:[..]}                                         -> result reply (a failure may add
                                                                "blockers", "certain"; a result whose
                                                                stream instance has ended, "exhausted")
Replies: ``{"v":1,"type":"result",...}``, ``{"v":1,"type":"hello",...}``, ``{"v":1,"type":"scene",...}``, and
errors ``{"v":1,"type":"error","code":..,"reason":..,"task":..}`` sent with ``reply_err``.

The scene itself never rides on an eval request: the request names the job and the scene's digest, and a
worker that lacks that world fetches the scene once from the job's scene queryable (keys.job_scene).
"""

from __future__ import annotations

import hashlib
import json
from typing import Any, Final, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from services.planner.evaluation import EvalRequest, EvalResult

VERSION: Final = 1
MAX_MESSAGE_BYTES = 16 * 1024 * 1024

# error codes a worker replies with
MALFORMED = "malformed"  # not JSON, or fields missing / of the wrong type
VERSION_MISMATCH = "version"
UNKNOWN_TYPE = "unknown-type"
SCENE = "scene"  # the job's scene could not be fetched or built
BACKEND = "backend"  # the backend raised (a bug in a stream implementation); the worker keeps serving
DRAINING = "draining"  # the worker is shutting down; send it elsewhere


class ProtocolError(Exception):
    def __init__(self, code: str, reason: str, task: str | None = None) -> None:
        super().__init__(reason)
        self.code, self.reason, self.task = code, reason, task


class _Msg(BaseModel):
    model_config = ConfigDict(extra="forbid")
    v: Literal[1] = VERSION


class HelloRequest(_Msg):
    type: Literal["hello"] = "hello"


class EvalMessage(_Msg):
    type: Literal["eval"] = "eval"
    task: str = Field(min_length=1, max_length=200)
    job: str = Field(min_length=1, max_length=200)
    digest: str = Field(min_length=1, max_length=128)
    stream: str = Field(min_length=1, max_length=200)
    inputs: list[Any]
    state: Any = None
    seed: int
    samples: int = Field(1, ge=1, le=1000)
    verify: list[Any] | None = None
    index: int = Field(0, ge=0)
    instance_seed: int = 0

    def to_request(self) -> EvalRequest:
        return EvalRequest(
            stream=self.stream,
            inputs=tuple(self.inputs),
            state=self.state,
            seed=self.seed,
            samples=self.samples,
            verify=None if self.verify is None else tuple(self.verify),
            index=self.index,
            instance_seed=self.instance_seed,
        )


class HelloReply(_Msg):
    model_config = ConfigDict(extra="allow")  # newer workers may tell more
    type: Literal["hello"] = "hello"
    worker: str
    concurrency: int = Field(ge=1)
    pid: int = 0
    host: str = ""
    families: list[str] = Field(default_factory=list)
    packages: list[str] = Field(default_factory=list)  # domain packages served (besides the families)


class ResultReply(_Msg):
    type: Literal["result"] = "result"
    task: str
    ok: bool
    outputs: list[list[Any]] = Field(default_factory=list)
    cost: float = 0.0
    reason: str | None = None
    elapsed_s: float = 0.0
    worker: str | None = None
    blockers: list[str] = Field(default_factory=list)
    certain: bool = False
    exhausted: bool = False

    def to_result(self) -> EvalResult:
        return EvalResult(
            ok=self.ok,
            outputs=self.outputs,
            cost=self.cost,
            reason=self.reason,
            elapsed_s=self.elapsed_s,
            worker=self.worker,
            blockers=list(self.blockers),
            certain=self.certain,
            exhausted=self.exhausted,
        )


class ErrorReply(_Msg):
    type: Literal["error"] = "error"
    code: str
    reason: str
    task: str | None = None


class SceneReply(_Msg):
    type: Literal["scene"] = "scene"
    job: str
    digest: str
    scene: dict[str, Any]


def dumps(obj: dict[str, Any] | BaseModel) -> bytes:
    if isinstance(obj, BaseModel):
        obj = obj.model_dump(exclude_none=False)
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def scene_digest(scene: dict[str, Any]) -> str:
    """A stable digest of a scene (canonical JSON), so a cached world is never used for another scene."""
    blob = json.dumps(scene, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    return hashlib.sha256(blob).hexdigest()[:32]


def _load(data: bytes) -> dict[str, Any]:
    if len(data) > MAX_MESSAGE_BYTES:
        raise ProtocolError(
            MALFORMED, f"message of {len(data)} bytes exceeds the {MAX_MESSAGE_BYTES}-byte limit"
        )
    try:
        obj = json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(MALFORMED, f"message is not JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise ProtocolError(MALFORMED, f"message must be a JSON object, got {type(obj).__name__}")
    v = obj.get("v")
    if v != VERSION:
        raise ProtocolError(
            VERSION_MISMATCH,
            f"protocol version {v!r} is not supported (this side speaks {VERSION}); "
            "run the same etamp version on the coordinator and the workers",
            task=_task_of(obj),
        )
    return obj


def _task_of(obj: dict[str, Any]) -> str | None:
    task = obj.get("task")
    return task if isinstance(task, str) else None


_Model = TypeVar("_Model", bound=BaseModel)


def _validate(model: type[_Model], obj: dict[str, Any]) -> _Model:
    try:
        return model.model_validate(obj)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or 'message'}: {e['msg']}" for e in exc.errors()[:5]
        )
        raise ProtocolError(
            MALFORMED, f"invalid {obj.get('type')} message: {problems}", task=_task_of(obj)
        ) from None


def decode_request(data: bytes) -> HelloRequest | EvalMessage:
    """Parse a request a worker received; raise ProtocolError (with a code for the error reply)."""
    obj = _load(data)
    kind = obj.get("type")
    if kind == "eval":
        return _validate(EvalMessage, obj)
    if kind == "hello":
        return _validate(HelloRequest, obj)
    raise ProtocolError(
        UNKNOWN_TYPE, f"unknown request type {kind!r}: expected 'eval' or 'hello'", task=_task_of(obj)
    )


def decode_reply(data: bytes) -> ResultReply | HelloReply | ErrorReply | SceneReply:
    obj = _load(data)
    kind = obj.get("type")
    models: dict[str, type[ResultReply | HelloReply | ErrorReply | SceneReply]] = {
        "result": ResultReply,
        "hello": HelloReply,
        "error": ErrorReply,
        "scene": SceneReply,
    }
    if kind not in models:
        raise ProtocolError(UNKNOWN_TYPE, f"unknown reply type {kind!r}")
    return _validate(models[kind], obj)


def eval_message(task: str, job: str, digest: str, request: EvalRequest) -> bytes:
    msg = {
        "v": VERSION,
        "type": "eval",
        "task": task,
        "job": job,
        "digest": digest,
        "stream": request.stream,
        "inputs": list(request.inputs),
        "state": request.state,
        "seed": request.seed,
        "samples": request.samples,
    }
    if request.verify is not None:
        msg["verify"] = list(request.verify)
    if request.index or request.instance_seed:
        msg.update(index=request.index, instance_seed=request.instance_seed)
    return dumps(msg)


def result_message(task: str, result: EvalResult) -> bytes:
    msg = {
        "v": VERSION,
        "type": "result",
        "task": task,
        "ok": result.ok,
        "outputs": result.outputs,
        "cost": result.cost,
        "reason": result.reason,
        "elapsed_s": result.elapsed_s,
        "worker": result.worker,
    }
    if not result.ok:
        msg.update(blockers=list(result.blockers), certain=result.certain)
    if result.exhausted:
        msg["exhausted"] = True
    return dumps(msg)


def error_message(code: str, reason: str, task: str | None = None) -> bytes:
    return dumps({"v": VERSION, "type": "error", "code": code, "reason": reason, "task": task})


HELLO = dumps({"v": VERSION, "type": "hello"})
