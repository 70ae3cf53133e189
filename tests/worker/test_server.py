"""One real worker process (etamp worker, worker/server.py) on loopback Zenoh, spoken to with raw messages:
bad batches, states it does not hold, the old protocol, SIGTERM, a duplicate id."""

from __future__ import annotations

import json
import queue
import signal
import time
from typing import Any

import pytest
import zenoh

from services.bus import codec, keys
from services.bus.config import BusConfig, free_port
from services.planner.evaluation import EvalRequest
from tests.e2e.bus_support import SLEEP_SCENE, loopback_peer, processes, spawn, wait_until, worker_args

pytestmark = pytest.mark.timeout(60)
DEP = "t-worker"
POOL = "p1"


class Harness:
    """A coordinator-side session: serves the sleep scene, watches the worker's token, reads the replies a
    pool would read."""

    def __init__(self) -> None:
        cfg = loopback_peer()
        self.endpoint = cfg.listen[0]
        self.session = cfg.open()
        self.digest = codec.scene_digest(SLEEP_SCENE)
        scene = codec.scene_message("j1", self.digest, SLEEP_SCENE)
        self.scene_q = self.session.declare_queryable(
            keys.job_scene(DEP, "j1"), lambda q: (q.reply(q.key_expr, scene), q.drop())
        )
        self.events: list[tuple[float, str]] = []
        self.sub = self.session.liveliness().declare_subscriber(
            keys.workers_alive_pattern(DEP),
            lambda s: self.events.append((time.monotonic(), str(s.kind).rsplit(".", 1)[-1])),
            history=True,
        )
        self.replies: queue.SimpleQueue[tuple[float, codec.Reply]] = queue.SimpleQueue()
        self.out = self.session.declare_subscriber(
            keys.pool_out(DEP, POOL),
            lambda s: [
                self.replies.put((time.monotonic(), r)) for r in codec.decode_replies(s.payload.to_bytes())
            ],
        )
        self.bid = 0

    def send(self, wid: str, items: list[tuple[int, bytes]], states: dict[str, Any] | None = None) -> None:
        self.bid += 1
        blobs = [(d, codec.pack(s)) for d, s in (states or {}).items()]
        msg = codec.batch_message(codec.batch_prefix(POOL), self.bid, [(t, 1, i) for t, i in items], blobs)
        self.session.put(keys.worker_in(DEP, wid), msg)

    def item(
        self, tid: int, ms: float, stream: str = "sleep", job: str = "j1", state: str | None = None
    ) -> bytes:
        req = EvalRequest(stream, (ms,), None, seed=3)
        return codec.eval_item(tid, job, self.digest, req, state)

    def next(self, timeout: float = 20.0) -> codec.Reply:
        return self.replies.get(timeout=timeout)[1]

    def hello(self, wid: str, payload: bytes | None = None) -> zenoh.Reply:
        replies = list(
            self.session.get(
                keys.worker_eval(DEP, wid), payload=payload or codec.hello_request(POOL), timeout=10
            )
        )
        assert len(replies) == 1, f"expected one reply, got {len(replies)}"
        return replies[0]

    def close(self) -> None:
        for handle in (self.out, self.sub, self.scene_q):
            handle.undeclare()
        self.session.close()


@pytest.fixture
def harness():
    h = Harness()
    try:
        yield h
    finally:
        h.close()


def start_worker(h: Harness, procs: list, wid: str = "w0", *extra: str):
    p = spawn([*worker_args(h.endpoint, DEP, wid), *extra])
    procs.append(p)
    wait_until(lambda: any(k == "PUT" for _, k in h.events), 30, "the worker's liveliness token")
    return p


def test_bad_requests_get_error_replies_and_the_worker_keeps_serving(harness: Harness) -> None:
    with processes() as procs:
        start_worker(harness, procs)
        harness.send("w0", [(1, harness.item(1, 1))])
        first = harness.next()
        assert isinstance(first, codec.ResultMsg) and first.tid == 1 and first.result.ok
        # an item that breaks the schema: an error for that task, the rest of its batch served
        bad = codec.pack([2, "job", "d", "sleep", "not-a-list", None, 3, 1, None, 0, 0])
        harness.send("w0", [(2, bad), (3, harness.item(3, 1))])
        err, served = harness.next(), harness.next()
        assert isinstance(err, codec.ItemError) and err.code == codec.MALFORMED and "inputs" in err.reason
        assert err.tid == 2 and isinstance(served, codec.ResultMsg) and served.tid == 3
        # a batch that cannot be read at all, but says where it is from: an error for the whole batch
        harness.session.put(keys.worker_in(DEP, "w0"), codec.pack([2, "batch", POOL, 99, [[1, []]], {}]))
        whole = harness.next()
        assert isinstance(whole, codec.BatchError) and whole.bid == 99 and whole.code == codec.MALFORMED
        # a job whose scene nobody serves, a state it was never sent, a stream that raises: each named
        harness.send("w0", [(4, harness.item(4, 1, job="no-such-job"))])
        assert (lambda r: (type(r), r.tid, r.code))(harness.next()) == (codec.ItemError, 4, codec.SCENE)
        harness.send("w0", [(5, harness.item(5, 1, state="never-sent"))])
        missing = harness.next()
        assert isinstance(missing, codec.ItemError) and missing.code == codec.STATE and missing.tid == 5
        harness.send("w0", [(6, harness.item(6, 0, stream="raise"))])
        raised = harness.next()
        assert isinstance(raised, codec.ItemError) and raised.code == codec.BACKEND
        assert "RuntimeError" in raised.reason
        # garbage nobody can answer is dropped; the worker lives on
        harness.session.put(keys.worker_in(DEP, "w0"), b"\x00\x01garbage")
        harness.send("w0", [(7, harness.item(7, 5, state="s1"))], {"s1": {"robot": [0.0]}})
        served = harness.next()
        assert isinstance(served, codec.ResultMsg) and served.tid == 7 and served.wid == "w0"
        hello = codec.decode_hello_reply(harness.hello("w0").ok.payload.to_bytes())
        assert hello.info["served"] == 3 and hello.info["worlds"] == 1 and hello.states > 0
        assert procs[0].poll() is None


def test_a_coordinator_of_the_old_protocol_is_told_the_versions_differ(harness: Harness) -> None:
    with processes() as procs:
        start_worker(harness, procs)
        old = b'{"v":1,"type":"eval","task":"t1","job":"j1","digest":"d","stream":"sleep","inputs":[1],'
        old += b'"seed":1}'
        reply = harness.hello("w0", old)
        assert reply.ok is None
        body = json.loads(reply.err.payload.to_bytes())  # JSON the old side reads: "v": 2 is not its own
        assert body["v"] == 2 and body["code"] == codec.VERSION_MISMATCH
        assert "wire protocol 1" in body["reason"] and "same etamp version" in body["reason"]
        newer = harness.hello("w0", codec.pack([3, "hello", POOL]))
        assert b"wire protocol 3" in newer.err.payload.to_bytes()


def test_sigterm_tells_the_pool_finishes_held_work_then_exits(harness: Harness) -> None:
    with processes() as procs:
        p = start_worker(harness, procs)
        harness.send("w0", [(1, harness.item(1, 800))])
        wait_until(
            lambda: codec.decode_hello_reply(harness.hello("w0").ok.payload.to_bytes()).info["busy"] == 1,
            20,
            "the evaluation to run",
        )
        p.send_signal(signal.SIGTERM)
        notice, result = harness.next(), harness.next()
        assert isinstance(notice, codec.Draining) and notice.wid == "w0"
        assert isinstance(result, codec.ResultMsg) and result.tid == 1 and result.result.ok
        assert p.wait(timeout=10) == 0
        gone = [t for t, k in harness.events if k == "DELETE"]
        assert gone, "the token disappears on SIGTERM"


def test_a_second_worker_with_a_live_id_refuses_to_start(tmp_path) -> None:
    router = f"tcp/127.0.0.1:{free_port()}"
    with processes() as procs:
        procs.append(spawn(["router", "--listen", router]))
        procs.append(spawn(worker_args(router, DEP, "w0", mode="client")))
        session = BusConfig(mode="client", connect=(router,)).open()
        try:
            wait_until(
                lambda: any(
                    r.ok is not None
                    for r in session.liveliness().get(keys.worker_token(DEP, "w0"), timeout=1.0)
                ),
                30,
                "the first worker",
            )
            log = tmp_path / "dup.log"
            dup = spawn(worker_args(router, DEP, "w0", mode="client"), log=log)
            procs.append(dup)
            assert dup.wait(timeout=30) == 2
            text = log.read_text()
            assert (
                "worker id 'w0' is already live in deployment 't-worker'" in text and "Traceback" not in text
            )
            hello = list(
                session.get(keys.worker_eval(DEP, "w0"), payload=codec.hello_request(POOL), timeout=5)
            )
            assert len(hello) == 1 and hello[0].ok is not None  # the first one serves on, alone
        finally:
            session.close()
