"""Asynchronous stream evaluation: the contract between the tree search and whoever evaluates streams.

The search submits a request and gets a future; the in-process evaluator (tests, ``etamp plan``) and the
Zenoh worker pool (``services/bus``) both implement :class:`StreamEvaluator`. Every value that crosses this
interface is JSON-able (numbers, strings, lists, dicts), so a request can travel to any worker.
"""

from __future__ import annotations

from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any, Protocol

JSON = Any  # a JSON-able value


@dataclass(frozen=True)
class EvalRequest:
    """Evaluate ``stream`` on concrete ``inputs`` in world ``state``.

    ``samples`` > 1 asks a decision (free-generator) stream for several candidate outputs at once, from which
    the search picks the one farthest from the existing siblings (Voronoi-style, Alg. 5). ``seed`` makes
    the evaluation reproducible wherever it runs. ``verify`` asks instead whether an output tuple that an
    earlier evaluation of the same stream and inputs produced (in another state) is still valid in
    ``state``: the answer is ``ok`` with ``outputs=[verify]``, or a failure saying what is in the way now.
    """

    stream: str
    inputs: tuple[JSON, ...]
    state: JSON
    seed: int
    samples: int = 1
    verify: tuple[JSON, ...] | None = None
    # which sample of the stream instance this is (0, 1, ...), and the seed of the instance itself (the same
    # for all its samples): a generator-style stream gives item ``index`` of one seeded generator
    index: int = 0
    instance_seed: int = 0


@dataclass
class EvalResult:
    """``ok`` with one output tuple per candidate (values in the stream's declared output order), or a
    failure with a ``reason``. ``cost`` is the motion cost this evaluation adds (eq. 13's motionCost).
    A failure may name its ``blockers`` and say it is ``certain`` (e.g. a body larger than the region).
    ``exhausted``: the instance's generator has ended, so no later sample exists (the search then stops
    asking for more: a decision over it becomes a finite choice, a transition over it a fixed step)."""

    ok: bool
    outputs: list[list[JSON]] = field(default_factory=list)
    cost: float = 0.0
    reason: str | None = None
    elapsed_s: float = 0.0
    worker: str | None = None  # who evaluated it (for statistics)
    # failures only: the scene objects that were in the way (the failure-directed skeleton choice moves
    # them first), and whether the failure is certain: no output exists for these inputs in any state
    blockers: list[str] = field(default_factory=list)
    certain: bool = False
    # the stream instance has no outputs past these: its generator ended (a test, a function of its inputs
    # such as PDDLStream's from_fn, a finite generator), so asking for a later sample would bring nothing
    exhausted: bool = False


class EvaluatorUnavailable(RuntimeError):
    """Raised through a future when no evaluation can happen at all (e.g. no live worker for too long).

    Unlike a failed stream (an ``EvalResult`` with ``ok=False``), this ends the whole search: the message
    says what is missing and how to fix it.
    """


class StreamEvaluator(Protocol):
    def submit(self, request: EvalRequest) -> Future[EvalResult]:
        """Start evaluating; the future resolves to an EvalResult (failures are results, not exceptions)."""
        ...

    @property
    def capacity(self) -> int:
        """How many evaluations in flight keep this evaluator busy (sizes the playouts in flight)."""
        ...

    def close(self) -> None: ...
