"""Pure-logic tests of the bus wire format, key expressions and session configuration."""

from __future__ import annotations

import json

import pytest

from services.bus import codec, keys
from services.bus.config import BusConfig, check_endpoint, coordinator_config, worker_config
from services.planner.evaluation import EvalRequest, EvalResult


def test_eval_message_round_trip() -> None:
    req = EvalRequest("sample-pose", ("body1", "region2"), {"poses": {"body1": [0, 0, 0]}}, seed=7, samples=3)
    msg = codec.decode_request(codec.eval_message("t-1", "job-1", "abc", req))
    assert isinstance(msg, codec.EvalMessage)
    assert (msg.task, msg.job, msg.digest) == ("t-1", "job-1", "abc")
    assert msg.to_request() == req


def test_result_round_trip() -> None:
    res = EvalResult(ok=True, outputs=[[1.5, "x"]], cost=0.25, elapsed_s=0.01, worker="w0")
    reply = codec.decode_reply(codec.result_message("t-9", res))
    assert isinstance(reply, codec.ResultReply) and reply.task == "t-9"
    assert reply.to_result() == res


def test_verify_request_and_failure_details_round_trip() -> None:
    req = EvalRequest(
        "inverse-kinematics", ("body1", [0, 0, 0, 0]), None, seed=1, verify=([1.0], {"path": []})
    )
    assert codec.decode_request(codec.eval_message("t", "j", "d", req)).to_request() == req
    res = EvalResult(ok=False, reason="blocked", blockers=["body2", "body3"], certain=True, worker="w0")
    assert codec.decode_reply(codec.result_message("t", res)).to_result() == res


@pytest.mark.parametrize(
    ("data", "code", "words"),
    [
        (b"\xff\xfe not json", codec.MALFORMED, "not JSON"),
        (b"[1, 2]", codec.MALFORMED, "JSON object"),
        (b'{"type": "eval"}', codec.VERSION_MISMATCH, "protocol version"),
        (b'{"v": 2, "type": "eval"}', codec.VERSION_MISMATCH, "same etamp version"),
        (b'{"v": 1, "type": "teleport"}', codec.UNKNOWN_TYPE, "teleport"),
        (b'{"v": 1, "type": "eval", "task": "t"}', codec.MALFORMED, "job"),
        (
            b'{"v": 1, "type": "eval", "task": "t", "job": "j", "digest": "d", "stream": "s", "inputs": [], '
            b'"seed": "x"}',
            codec.MALFORMED,
            "seed",
        ),
    ],
)
def test_bad_requests_are_named(data: bytes, code: str, words: str) -> None:
    with pytest.raises(codec.ProtocolError) as info:
        codec.decode_request(data)
    assert info.value.code == code
    assert words in info.value.reason


def test_error_keeps_task_id_when_present() -> None:
    with pytest.raises(codec.ProtocolError) as info:
        codec.decode_request(b'{"v": 1, "type": "eval", "task": "t-3"}')
    assert info.value.task == "t-3"
    err = codec.decode_reply(codec.error_message(info.value.code, info.value.reason, info.value.task))
    assert isinstance(err, codec.ErrorReply) and err.task == "t-3"


def test_scene_digest_is_canonical() -> None:
    a = {"family": "sleep", "seed": 1, "bodies": [{"name": "b", "size": [1, 2]}]}
    b = json.loads(json.dumps(a, sort_keys=True))  # another key order
    assert codec.scene_digest(a) == codec.scene_digest(dict(reversed(list(b.items()))))
    assert codec.scene_digest(a) != codec.scene_digest({**a, "seed": 2})


def test_non_json_values_are_refused() -> None:
    with pytest.raises(ValueError):
        codec.result_message("t", EvalResult(ok=True, outputs=[[float("nan")]]))


def test_keys_follow_design() -> None:
    assert keys.worker_token("prod", "w-1") == "etamp/prod/workers/w-1"
    assert keys.worker_eval("prod", "w-1") == "etamp/prod/workers/w-1/eval"
    assert keys.workers_alive_pattern("prod") == "etamp/prod/workers/*"
    assert keys.worker_id_of("etamp/prod/workers/w-1") == "w-1"
    for bad in ("", "a/b", "x*", "$y", "with space"):
        with pytest.raises(ValueError, match="invalid deployment"):
            keys.worker_token(bad, "w")


def test_endpoints_are_checked() -> None:
    assert check_endpoint("tcp/10.0.0.1:7447")
    for bad in ("10.0.0.1:7447", "tcp/host", "tcp/:80", "http/x:1", "tcp/h:99999"):
        with pytest.raises(ValueError, match=r"e\.g\. tcp/127\.0\.0\.1:7447"):
            check_endpoint(bad)


def test_session_configs() -> None:
    w = worker_config(["tcp/127.0.0.1:7447"]).to_zenoh()
    assert json.loads(w.get_json("transport/link/tx/lease")) == 2000
    assert json.loads(w.get_json("scouting/multicast/enabled")) is False
    assert json.loads(w.get_json("listen/endpoints")) == []
    assert json.loads(w.get_json("mode")) == "client"
    c = coordinator_config()
    assert c.mode == "peer" and c.listen[0].startswith("tcp/127.0.0.1:")
    assert coordinator_config(connect=["tcp/r:7447"]).mode == "client"
    with pytest.raises(ValueError, match="--connect"):
        worker_config([])
    with pytest.raises(ValueError, match="needs --connect"):
        BusConfig(mode="client").to_zenoh()
