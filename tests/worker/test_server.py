"""One real worker process (etamp worker, worker/server.py) on loopback Zenoh, spoken to with raw queries: bad
messages, SIGTERM, a duplicate id."""

from __future__ import annotations

import json
import signal
import threading
import time

import pytest
import zenoh

from services.bus import codec, keys
from services.bus.config import BusConfig, free_port
from services.planner.evaluation import EvalRequest
from tests.e2e.bus_support import SLEEP_SCENE, loopback_peer, processes, spawn, wait_until, worker_args

pytestmark = pytest.mark.timeout(60)
DEP = "t-worker"


class Harness:
    """A coordinator-side session that serves the sleep scene and watches the worker's token."""

    def __init__(self) -> None:
        cfg = loopback_peer()
        self.endpoint = cfg.listen[0]
        self.session = cfg.open()
        self.digest = codec.scene_digest(SLEEP_SCENE)
        scene = codec.dumps(
            {"v": 1, "type": "scene", "job": "j1", "digest": self.digest, "scene": SLEEP_SCENE}
        )
        self.scene_q = self.session.declare_queryable(
            keys.job_scene(DEP, "j1"), lambda q: (q.reply(q.key_expr, scene), q.drop())
        )
        self.events: list[tuple[float, str]] = []
        self.sub = self.session.liveliness().declare_subscriber(
            keys.workers_alive_pattern(DEP),
            lambda s: self.events.append((time.monotonic(), str(s.kind).rsplit(".", 1)[-1])),
            history=True,
        )

    def ask(self, wid: str, payload: bytes, timeout: float = 10.0) -> tuple[str, dict]:
        """One query; ('ok'|'err', decoded JSON) of its single reply."""
        replies = list(self.session.get(keys.worker_eval(DEP, wid), payload=payload, timeout=timeout))
        assert len(replies) == 1, f"expected one reply, got {len(replies)}"
        r = replies[0]
        if r.ok is not None:
            return "ok", json.loads(r.ok.payload.to_bytes())
        return "err", json.loads(r.err.payload.to_bytes())

    def eval_msg(self, task: str, ms: float, stream: str = "sleep") -> bytes:
        return codec.eval_message(task, "j1", self.digest, EvalRequest(stream, (ms,), None, seed=3))

    def close(self) -> None:
        self.sub.undeclare()
        self.scene_q.undeclare()
        self.session.close()


@pytest.fixture
def harness():
    h = Harness()
    try:
        yield h
    finally:
        h.close()


def start_worker(h: Harness, procs: list, wid: str = "w0"):
    p = spawn(worker_args(h.endpoint, DEP, wid))
    procs.append(p)
    wait_until(lambda: any(k == "PUT" for _, k in h.events), 30, "the worker's liveliness token")
    return p


def test_bad_requests_get_error_replies_and_the_worker_keeps_serving(harness: Harness) -> None:
    with processes() as procs:
        start_worker(harness, procs)
        assert harness.ask("w0", harness.eval_msg("t0", 1))[0] == "ok"
        bad = {
            b"": codec.MALFORMED,
            b"\x00\x01garbage": codec.MALFORMED,
            b'{"v": 1, "type": "launch-missiles"}': codec.UNKNOWN_TYPE,
            b'{"v": 99, "type": "eval"}': codec.VERSION_MISMATCH,
            b'{"v": 1, "type": "eval", "task": "t1", "stream": "sleep"}': codec.MALFORMED,
        }
        for payload, code in bad.items():
            kind, body = harness.ask("w0", payload)
            assert (kind, body["code"]) == ("err", code), payload
            assert body["reason"]
        # a request for a job whose scene nobody serves: a clear scene error, not a hang
        kind, body = harness.ask(
            "w0",
            codec.eval_message("t2", "no-such-job", "d", EvalRequest("sleep", (1,), None, 0)),
            timeout=20,
        )
        assert (kind, body["code"], body["task"]) == ("err", codec.SCENE, "t2")
        assert "no-such-job" in body["reason"]
        # a stream that raises: error reply with the exception, and the worker lives on
        kind, body = harness.ask("w0", harness.eval_msg("t3", 0, stream="raise"))
        assert (kind, body["code"]) == ("err", codec.BACKEND) and "RuntimeError" in body["reason"]
        kind, body = harness.ask("w0", harness.eval_msg("t4", 5))
        assert kind == "ok" and body["task"] == "t4" and body["ok"] and body["worker"] == "w0"
        kind, hello = harness.ask("w0", codec.HELLO)
        assert hello["served"] == 2 and hello["errors"] == 7 and hello["worlds"] == 1
        assert procs[0].poll() is None


def test_sigterm_finishes_held_work_then_exits(harness: Harness) -> None:
    with processes() as procs:
        p = start_worker(harness, procs)
        got: list[tuple[float, bytes]] = []
        done = threading.Event()
        harness.session.get(
            keys.worker_eval(DEP, "w0"),
            zenoh.handlers.Callback(
                lambda r: got.append((time.monotonic(), r.ok.payload.to_bytes() if r.ok else b"err")),
                done.set,
            ),
            payload=harness.eval_msg("slow", 800),
            timeout=10,
        )
        time.sleep(0.2)  # the evaluation is running
        p.send_signal(signal.SIGTERM)
        assert done.wait(10)
        assert p.wait(timeout=10) == 0
        assert len(got) == 1 and json.loads(got[0][1])["task"] == "slow"
        gone = [t for t, k in harness.events if k == "DELETE"]
        assert gone and gone[0] < got[0][0], "the token must disappear before the held work finishes"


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
            hello = list(session.get(keys.worker_eval(DEP, "w0"), payload=codec.HELLO, timeout=5))
            assert len(hello) == 1 and hello[0].ok is not None  # the first one serves on, alone
        finally:
            session.close()
