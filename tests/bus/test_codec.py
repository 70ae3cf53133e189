"""Pure-logic tests of the bus wire format, key expressions, session configuration and the role rules."""

from __future__ import annotations

import json

import msgpack
import pytest

from services.bus import codec, keys, roles
from services.bus.config import BusConfig, check_endpoint, coordinator_config, worker_config
from services.planner.evaluation import EvalRequest, EvalResult

POOL = codec.batch_prefix("pool-1")


def _batch(requests: list[EvalRequest], states: dict[str, object] | None = None) -> bytes:
    items = [
        (i, 1, codec.eval_item(i, "job-1", "abc", r, r.state_digest)) for i, r in enumerate(requests, start=1)
    ]
    blobs = [(d, codec.pack(s)) for d, s in (states or {}).items()]
    return codec.batch_message(POOL, 7, items, blobs)


def test_a_batch_round_trip_carries_each_request_and_the_states_it_names() -> None:
    state = {"poses": {"body1": [0, 0, 0]}, "robot": [0.1, 0.2]}
    reqs = [
        EvalRequest("sample-pose", ("body1", "region2"), state, seed=7, samples=3, state_digest="s1"),
        EvalRequest("plan-motion", ([0.0, 1.0], [1.0, 0.0]), None, seed=2**62, index=4, instance_seed=-5),
        EvalRequest("inverse-kinematics", ("body1", [0, 0, 0, 0]), state, seed=1, verify=([1.0], {"p": []})),
    ]
    reqs[2] = EvalRequest(**{**reqs[2].__dict__, "state_digest": "s1"})
    batch = codec.decode_batch(_batch(reqs, {"s1": state}))
    assert (batch.pool, batch.bid, list(batch.states)) == ("pool-1", 7, ["s1"])
    for item, req in zip(batch.items, reqs, strict=True):
        assert (item.job, item.digest, item.attempt) == ("job-1", "abc", 1)
        assert item.to_request(batch.states.get(item.state_ref) if item.state_ref else None) == req


def test_batches_are_built_by_concatenation_as_msgpack_reads_them() -> None:
    req = EvalRequest("sleep", (20.0,), None, seed=3)
    item = codec.eval_item(300, "j", "d", req, None)
    msg = codec.batch_message(POOL, 70_000, [(300, 200, item)] * 20, [("x" * 20, codec.pack([1, 2]))] * 17)
    v, kind, pool, bid, items, states = msgpack.unpackb(msg)
    assert (v, kind, pool, bid, len(items)) == (2, "batch", "pool-1", 70_000, 20)
    assert items[0] == [200, [300, "j", "d", "sleep", [20.0], None, 3, 1, None, 0, 0]]
    assert states == {"x" * 20: [1, 2]}
    assert codec.peek_batch(msg) == codec.BatchHeader("pool-1", 70_000)


def test_replies_round_trip_every_kind_of_entry() -> None:
    ok = EvalResult(ok=True, outputs=[[1.5, "x"]], cost=0.25, elapsed_s=0.01, worker="w0", exhausted=True)
    failed = EvalResult(ok=False, reason="blocked", blockers=["body2", "body3"], certain=True, worker="w0")
    entries = [
        codec.result_entry(1, 2, ok),
        codec.result_entry(3, 1, failed),
        codec.item_error(4, 1, codec.SCENE, "no scene"),
        codec.batch_error(9, codec.MALFORMED, "unreadable"),
        codec.DRAINING_ENTRY,
    ]
    got = codec.decode_replies(codec.replies_message("w0", entries))
    assert got == [
        codec.ResultMsg("w0", 1, 2, ok),
        codec.ResultMsg("w0", 3, 1, failed),
        codec.ItemError("w0", 4, 1, codec.SCENE, "no scene"),
        codec.BatchError("w0", 9, codec.MALFORMED, "unreadable"),
        codec.Draining("w0"),
    ]


def test_a_hello_round_trip_and_its_checks() -> None:
    hello = codec.decode_control(codec.hello_request("pool-1"))
    assert hello == codec.Hello("pool-1")
    info = {"worker": "w0", "concurrency": 4, "packages": ["examples.blocks1d"], "states": 512, "rss_mb": 50}
    got = codec.decode_hello_reply(codec.hello_reply(info))
    assert (got.worker, got.concurrency, got.packages, got.states) == ("w0", 4, ("examples.blocks1d",), 512)
    with pytest.raises(codec.ProtocolError, match="concurrency"):
        codec.decode_hello_reply(codec.hello_reply({**info, "concurrency": 0}))


def test_the_old_json_protocol_is_a_version_mismatch_on_both_sides() -> None:
    # what a version-1 coordinator sends, and what a version-1 worker answers a version-2 hello with
    old_eval = b'{"v":1,"type":"eval","task":"t-3","job":"j","digest":"d","stream":"s","inputs":[],"seed":1}'
    old_error = b'{"v":1,"type":"error","code":"malformed","reason":"message is not JSON","task":null}'
    for data in (old_eval, old_error):
        with pytest.raises(codec.ProtocolError) as info:
            codec.decode_control(data) if data is old_eval else codec.decode_hello_reply(data)
        assert info.value.code == codec.VERSION_MISMATCH
        assert "wire protocol 1" in info.value.reason and "same etamp version" in info.value.reason
    # and the answer a version-1 coordinator gets: JSON it parses, with a version it does not speak
    answer = json.loads(codec.legacy_version_error("worker w0: speaks 2"))
    assert answer["v"] == 2 and answer["type"] == "error" and answer["code"] == "version"


@pytest.mark.parametrize(
    ("data", "code", "words"),
    [
        (b"\xc1 not msgpack", codec.MALFORMED, "not wire protocol 2"),
        (codec.pack({"v": 2}), codec.MALFORMED, "array"),
        (codec.pack([3, "batch"]), codec.VERSION_MISMATCH, "wire protocol 3"),
        (codec.pack([2, "teleport"]), codec.UNKNOWN_TYPE, "teleport"),
        (codec.pack([2, "batch", "p", 1, [], {}]), codec.MALFORMED, "1-4096"),
        (codec.pack([2, "batch", "p", 1, [[1, [1, "j"]]], {}]), codec.MALFORMED, "11 fields"),
        (b"{", codec.MALFORMED, "without a protocol version"),
    ],
)
def test_bad_batches_are_named(data: bytes, code: str, words: str) -> None:
    with pytest.raises(codec.ProtocolError) as info:
        codec.decode_batch(data)
    assert info.value.code == code
    assert words in info.value.reason


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        (3, "", "stream"),
        (3, "s" * 201, "stream"),
        (4, "not a list", "inputs"),
        (5, 17, "state digest"),
        (6, "7", "seed"),
        (7, 1001, "samples"),
        (7, 0, "samples"),
        (8, {"x": 1}, "verify"),
        (9, -1, "index"),
    ],
)
def test_a_bad_field_names_itself_and_its_task_and_spares_the_rest(
    field: int, value: object, words: str
) -> None:
    fields: list[object] = [42, "job", "digest", "sleep", [1], None, 3, 1, None, 0, 0]
    fields[field] = value
    good = [43, "job", "digest", "sleep", [1], None, 3, 1, None, 0, 0]
    batch = codec.decode_batch(codec.pack([2, "batch", "p", 1, [[1, fields], [1, good]], {}]))
    [bad] = batch.bad
    assert (bad.tid, bad.attempt, bad.code) == (42, 1, codec.MALFORMED) and words in bad.reason
    assert [item.tid for item in batch.items] == [43]  # the rest of the batch is served


def test_the_size_limit_is_checked_before_decoding() -> None:
    with pytest.raises(codec.ProtocolError, match="exceeds"):
        codec.decode_batch(b"\x00" * (codec.MAX_MESSAGE_BYTES + 1))


def test_outputs_that_are_not_finite_numbers_or_not_values_are_refused() -> None:
    for outputs in ([[float("nan")]], [[1.0, [float("inf")]]], [[object()]]):
        with pytest.raises(ValueError):
            codec.result_entry(1, 1, EvalResult(ok=True, outputs=outputs))  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        codec.result_entry(1, 1, EvalResult(ok=True, outputs=[[1]], cost=float("nan")))


def test_a_result_with_fields_of_the_wrong_type_is_refused() -> None:
    bad = codec.pack(["r", 5, 1, "yes", [], 0.0, None, 0.0, [], False, False])
    with pytest.raises(codec.ProtocolError) as info:
        codec.decode_replies(codec.replies_message("w0", [bad]))
    assert info.value.code == codec.MALFORMED and info.value.task == 5


def test_scene_digest_is_canonical_and_the_scene_reply_round_trips() -> None:
    a = {"family": "sleep", "seed": 1, "bodies": [{"name": "b", "size": [1, 2]}]}
    b = json.loads(json.dumps(a, sort_keys=True))  # another key order
    assert codec.scene_digest(a) == codec.scene_digest(dict(reversed(list(b.items()))))
    assert codec.scene_digest(a) != codec.scene_digest({**a, "seed": 2})
    assert codec.decode_scene(codec.scene_message("j", codec.scene_digest(a), a)) == (
        "j",
        codec.scene_digest(a),
        a,
    )


def test_keys_follow_design() -> None:
    assert keys.worker_token("prod", "w-1") == "etamp/prod/workers/w-1"
    assert keys.worker_eval("prod", "w-1") == "etamp/prod/workers/w-1/eval"
    assert keys.worker_in("prod", "w-1") == "etamp/prod/workers/w-1/in"
    assert keys.pool_out("prod", "ab12") == "etamp/prod/pools/ab12/out"
    assert keys.workers_alive_pattern("prod") == "etamp/prod/workers/*"
    assert keys.worker_id_of("etamp/prod/workers/w-1") == "w-1"
    for bad in ("", "a/b", "x*", "$y", "with space"):
        with pytest.raises(ValueError, match="invalid deployment"):
            keys.worker_token(bad, "w")


def test_users_are_bound_to_roles_by_name() -> None:
    assert [
        roles.role_of(u) for u in ("worker", "worker-7", "worker_gpu", "api", "coordinator", "workers")
    ] == [
        "worker",
        "worker",
        "worker",
        "coordinator",
        "coordinator",
        "coordinator",
    ]
    acl = roles.access_control(["api", "coordinator", "worker"])
    assert acl["enabled"] and acl["default_permission"] == "deny"
    subjects = {s["id"]: s["usernames"] for s in acl["subjects"]}
    assert subjects == {"worker": ["worker"], "coordinator": ["api", "coordinator"]}
    rules = {r["id"]: r for r in acl["rules"]}
    worker_rules = [rules[r] for p in acl["policies"] if p["subjects"] == ["worker"] for r in p["rules"]]
    coordinator_rules = [
        rules[r] for p in acl["policies"] if p["subjects"] == ["coordinator"] for r in p["rules"]
    ]

    def allows(rules_: list[dict], flow: str, message: str, key: str) -> bool:
        return any(flow in r["flows"] and message in r["messages"] and key in r["key_exprs"] for r in rules_)

    # only a worker may hold a worker's token and inbox; only a coordinator may dispatch to one
    assert allows(worker_rules, "ingress", "liveliness_token", roles.TOKENS)
    assert not allows(coordinator_rules, "ingress", "liveliness_token", roles.TOKENS)
    assert allows(coordinator_rules, "ingress", "put", roles.INBOX)
    assert not allows(worker_rules, "ingress", "put", roles.INBOX)
    assert not allows(worker_rules, "ingress", "declare_liveliness_subscriber", roles.TOKENS)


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
    one_try = worker_config(["tcp/127.0.0.1:7447"]).to_zenoh(connect_timeout_ms=3000)
    assert json.loads(one_try.get_json("connect/timeout_ms"))["client"] == 3000
    c = coordinator_config()
    assert c.mode == "peer" and c.listen[0].startswith("tcp/127.0.0.1:")
    assert coordinator_config(connect=["tcp/r:7447"]).mode == "client"
    with pytest.raises(ValueError, match="--connect"):
        worker_config([])
    with pytest.raises(ValueError, match="needs --connect"):
        BusConfig(mode="client").to_zenoh()
