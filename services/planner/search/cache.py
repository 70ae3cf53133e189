"""Stream results shared by every skeleton, and the seeds that make them reproducible.

A result is keyed by ``(stream, concrete inputs, state digest, sample number, samples)``: the same stream
on the same values in the same world state is the same question, whichever skeleton asks it, so a
skeleton sharing a prefix with another pays nothing for it. The sample number (which new child of the
node this is) keeps stochastic transitions stochastic: the n-th sample of a motion is shared, the
(n+1)-th is new. The request's seed is derived from the config seed and that key, so equal keys get equal
answers wherever they are evaluated, and no two playouts share a random generator.
"""

from __future__ import annotations

import hashlib
import json
import threading
from concurrent.futures import Future
from typing import Any

from ..evaluation import EvalRequest, EvalResult, StreamEvaluator

_PRIMITIVE = (str, int, float, bool, type(None))


def canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=repr)


def inputs_key(inputs: tuple[Any, ...]) -> Any:
    """A hashable, canonical key for concrete inputs (primitives as they are: the common, cheap case)."""
    if all(type(x) in _PRIMITIVE for x in inputs):
        return inputs
    return canonical(inputs)


def digest(state: Any) -> str:
    """A canonical digest of a JSON-able world state."""
    return hashlib.blake2b(canonical(state).encode(), digest_size=12).hexdigest()


def derive_seed(seed: int, *parts: Any) -> int:
    h = hashlib.blake2b(canonical([seed, *parts]).encode(), digest_size=8)
    return int.from_bytes(h.digest(), "big") >> 1


class EvalCache:
    def __init__(self, evaluator: StreamEvaluator, seed: int) -> None:
        self._evaluator = evaluator
        self._seed = seed
        self._futures: dict[tuple[Any, ...], Future[EvalResult]] = {}
        self.hits = 0
        self.evaluations = 0
        # per stream kind (a re-check of an earlier output is its own kind): [evaluations, seconds], as the
        # evaluator measured them (EvalResult.elapsed_s); done callbacks may run on the evaluator's threads
        self._time: dict[str, list[float]] = {}
        self._time_lock = threading.Lock()

    def request(
        self,
        stream: str,
        inputs: tuple[Any, ...],
        state: Any,
        state_digest: str,
        n: int,
        samples: int = 1,
        verify: tuple[Any, ...] | None = None,
    ) -> Future[EvalResult]:
        """``verify``: ask whether these outputs (of an earlier evaluation) still hold in ``state``."""
        key = (
            stream,
            inputs_key(inputs),
            state_digest,
            n,
            samples,
            None if verify is None else canonical(verify),
        )
        future = self._futures.get(key)
        if future is not None and not (
            future.done() and (future.cancelled() or future.exception() is not None)
        ):
            self.hits += 1
            return future
        # new, or lost to an infrastructure error (a worker died): evaluate again
        seed = derive_seed(self._seed, stream, canonical(inputs), state_digest, n, samples)
        instance = derive_seed(self._seed, stream, canonical(inputs), state_digest)
        request = EvalRequest(
            stream=stream,
            inputs=inputs,
            state=state,
            seed=seed,
            samples=samples,
            verify=verify,
            index=n * samples,
            instance_seed=instance,
            state_digest=None if state is None else state_digest,
        )
        future = self._evaluator.submit(request)
        self.evaluations += 1
        self._futures[key] = future
        kind = stream if verify is None else f"{stream} (verify)"
        future.add_done_callback(lambda f: self._timed(kind, f))
        return future

    def _timed(self, kind: str, future: Future[EvalResult]) -> None:
        if future.cancelled() or future.exception() is not None:
            return
        with self._time_lock:
            entry = self._time.setdefault(kind, [0, 0.0])
            entry[0] += 1
            entry[1] += future.result().elapsed_s

    def stream_time(self) -> dict[str, dict[str, float]]:
        """Evaluations and evaluation time per stream kind (seconds; mean in milliseconds)."""
        with self._time_lock:
            items = sorted((k, int(n), s) for k, (n, s) in self._time.items())
        return {
            k: {"evaluations": n, "seconds": round(s, 6), "mean_ms": round(1000 * s / n, 3)}
            for k, n, s in items
            if n
        }

    def pending(self) -> list[Future[EvalResult]]:
        return [f for f in self._futures.values() if not f.done()]

    def __len__(self) -> int:
        return len(self._futures)
