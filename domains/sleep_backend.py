"""CPU-free test streams (family ``sleep``): wait, fail on request, raise, or crash the worker.

Real code used by the dispatch benchmark and the fault tests: it measures the bus, not pybullet. A scene is
``{"family": "sleep", "seed": int, "build_ms": int}``; outputs are deterministic in (scene seed, request
seed, inputs), so the same request gives the same answer on every worker.

Streams (inputs -> one output tuple per sample):
- ``sleep(ms)``      waits ``ms`` milliseconds -> ``[ms, u]`` with ``u`` in [0, 1) drawn from the seeds
- ``fail(...)``      a stream failure (``ok=False``), as a real stream that finds no solution
- ``raise(...)``     raises inside the backend (a bug in a stream implementation)
- ``crash(code)``    ends the worker process at once (``os._exit``), as a segfault in a native library
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import time
from dataclasses import dataclass
from typing import Any

from services.planner.evaluation import EvalRequest, EvalResult

STREAMS = ("sleep", "fail", "raise", "crash")
MAX_SLEEP_MS = 60_000


@dataclass
class SleepWorld:
    seed: int
    built_at: float


class SleepBackend:
    family = "sleep"

    def build_world(self, scene: dict[str, Any]) -> SleepWorld:
        build_ms = int(scene.get("build_ms", 0))
        if build_ms:
            time.sleep(min(build_ms, MAX_SLEEP_MS) / 1000.0)
        return SleepWorld(seed=int(scene.get("seed", 0)), built_at=time.time())

    def evaluate(self, world: SleepWorld, request: EvalRequest) -> EvalResult:
        t0 = time.perf_counter()
        name = request.stream
        if name == "sleep":
            try:
                ms = float(request.inputs[0]) if request.inputs else 0.0
            except (TypeError, ValueError):
                return EvalResult(
                    ok=False, reason=f"sleep expects a number of milliseconds, got {request.inputs[0]!r}"
                )
            if not 0 <= ms <= MAX_SLEEP_MS:
                return EvalResult(ok=False, reason=f"sleep of {ms} ms is outside 0..{MAX_SLEEP_MS} ms")
            if ms > 0:  # time.sleep(0) still costs a syscall and a reschedule
                time.sleep(ms / 1000.0)
            rng = random.Random(request_seed(world.seed, request))
            outputs = [[ms, rng.random()] for _ in range(request.samples)]
            return EvalResult(ok=True, outputs=outputs, cost=ms / 1000.0, elapsed_s=time.perf_counter() - t0)
        if name == "fail":
            return EvalResult(ok=False, reason="requested failure", elapsed_s=time.perf_counter() - t0)
        if name == "raise":
            raise RuntimeError("requested exception in the sleep backend")
        if name == "crash":
            code = int(request.inputs[0]) if request.inputs and isinstance(request.inputs[0], int) else 70
            os._exit(code)
        return EvalResult(
            ok=False, reason=f"unknown stream {name!r} in family 'sleep'; known: {', '.join(STREAMS)}"
        )

    def close_world(self, world: SleepWorld) -> None:
        return None


def request_seed(scene_seed: int, request: EvalRequest) -> int:
    """The seed of a request's draw: the same (scene seed, request seed, inputs)
    draw the same on any worker."""
    blob = json.dumps([scene_seed, request.seed, list(request.inputs)], sort_keys=True, default=str).encode()
    return int.from_bytes(hashlib.sha256(blob).digest()[:8], "big")
