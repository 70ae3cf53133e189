"""In-process stream evaluation: the :class:`StreamEvaluator` that tests and ``etamp plan`` use.

``InProcessEvaluator(evaluate, workers=0)`` evaluates synchronously inside ``submit`` (the returned
future is already done: fully deterministic); ``workers > 0`` runs evaluations on a thread pool so that
several playouts can be in flight. An exception inside ``evaluate`` becomes a failed result whose
reason names the exception, never an exception out of the future.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

from .evaluation import EvalRequest, EvalResult, EvaluatorUnavailable


class InProcessEvaluator:
    def __init__(self, evaluate: Callable[[EvalRequest], EvalResult], workers: int = 0) -> None:
        if workers < 0:
            raise ValueError(f"workers must be >= 0 (0 = evaluate synchronously), got {workers}")
        self._evaluate = evaluate
        self._workers = workers
        self._pool = ThreadPoolExecutor(workers, thread_name_prefix="etamp-eval") if workers else None
        self.submitted = 0  # how many requests reached this evaluator (tests check the search's cache)

    @property
    def capacity(self) -> int:
        return max(1, self._workers)

    def _run(self, request: EvalRequest) -> EvalResult:
        start = time.perf_counter()
        try:
            result = self._evaluate(request)
        except EvaluatorUnavailable:
            raise  # nothing can be evaluated (or a stream broke its contract): the search ends, with why
        except Exception as exc:  # a stream bug is a failed evaluation, reported with its cause
            result = EvalResult(ok=False, reason=f"{request.stream} raised {type(exc).__name__}: {exc}")
        result.elapsed_s = time.perf_counter() - start
        if result.worker is None:
            result.worker = "in-process"
        return result

    def submit(self, request: EvalRequest) -> Future[EvalResult]:
        self.submitted += 1
        if self._pool is None:
            future: Future[EvalResult] = Future()
            try:
                future.set_result(self._run(request))
            except EvaluatorUnavailable as exc:
                future.set_exception(exc)
            return future
        return self._pool.submit(self._run, request)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)

    def __enter__(self) -> InProcessEvaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
