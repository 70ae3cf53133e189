"""Which sample of a stream instance a new child asks for, and what is known about how many there are.

A transition node's children are alternative samples of the streams in its segment. The n-th child used
to ask every stream for its n-th sample, which is wrong twice over: a stream downstream of one that gave a
new output has new inputs (a new instance, whose first sample is sample 0), and a stream that is a function
of its inputs (a test, PDDLStream's ``from_fn``: one output) has no n-th sample at all, so the child failed
with "produced nothing past sample n" and the node kept widening into such failures. Here each node counts,
per stream instance, the samples its children have taken (:class:`Draws`), and :class:`OutputCounts` keeps
what evaluations revealed: an instance whose generator ended has exactly that many outputs. A test has one
answer. A child in which no stream took a sample that no sibling took would repeat a sibling: the node is
then saturated (nothing new can come from it).
"""

from __future__ import annotations

from collections.abc import Generator
from concurrent.futures import Future
from typing import Any

from ..evaluation import EvalResult
from ..skeleton import StreamStep
from .cache import EvalCache, inputs_key

InstanceKey = tuple[str, Any, str]  # (stream, canonical concrete inputs, state digest or "-")


def instance_key(stream: str, inputs: tuple[Any, ...], state_digest: str) -> InstanceKey:
    return (stream, inputs_key(inputs), state_digest)


class OutputCounts:
    """The number of outputs of stream instances whose generators are known to have ended."""

    def __init__(self) -> None:
        self._counts: dict[InstanceKey, int] = {}

    def get(self, key: InstanceKey, test: bool = False) -> int | None:
        return 1 if test else self._counts.get(key)

    def learn(self, key: InstanceKey, index: int, result: EvalResult) -> None:
        """Record what a result of sample ``index`` revealed (``exhausted``: nothing past its outputs)."""
        if result.exhausted:
            n = index + (len(result.outputs) if result.ok else 0)
            self._counts[key] = min(n, self._counts.get(key, n))

    def __len__(self) -> int:
        return len(self._counts)


class Draws:
    """Per transition node: how many samples of each instance its children have taken."""

    __slots__ = ("taken",)

    def __init__(self) -> None:
        self.taken: dict[InstanceKey, int] = {}

    def next_index(self, key: InstanceKey) -> int:
        return self.taken.get(key, 0)

    def take(self, key: InstanceKey) -> None:
        self.taken[key] = self.taken.get(key, 0) + 1


def next_sample(
    cache: EvalCache,
    counts: OutputCounts,
    draws: Draws,
    key: InstanceKey,
    step: StreamStep,
    inputs: tuple[Any, ...],
    where: tuple[Any, str],
) -> Generator[Future[EvalResult], EvalResult, tuple[EvalResult, bool]]:
    """The next sample of a stream instance for a new child of a transition node (``where``: the state
    and digest it is evaluated in): the first one no sibling took, or (``fresh`` False) its last output
    again when it has no more (a test, a function of its inputs)."""
    index = draws.next_index(key)
    known = counts.get(key, test=not step.outputs)
    fresh = known is None or index < known
    if not fresh:
        index = max(0, (known or 0) - 1)
    result = yield cache.request(step.stream, inputs, where[0], where[1], index)
    counts.learn(key, index, result)
    if fresh and index > 0 and result.exhausted and not result.outputs:
        fresh = False  # no sample `index`: the instance ended there; its last output again
        index = max(0, (counts.get(key) or 1) - 1)
        result = yield cache.request(step.stream, inputs, where[0], where[1], index)
    if fresh:
        draws.take(key)
    return result, fresh
