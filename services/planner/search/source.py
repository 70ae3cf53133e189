"""Where the root's skeletons come from: a fixed list, or a producer that keeps planning while the search
runs (:class:`services.planner.skeletons.producer.SkeletonProducer`).

The search asks and takes answers in the order it asked (:class:`SkeletonSource`), so what it admits
depends on the task and its own (deterministic) questions, never on how fast a planner answered. Besides
``more`` it may ask for skeletons that obey failure hints (``directed``), and tell the source that a
stream instance can never succeed (``dead``).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any, Protocol

from ..skeleton import Skeleton


class SourceBatch(Protocol):
    request: int
    kind: str
    skeletons: list[Skeleton]
    status: str  # ok | exhausted | unsolvable | timeout | error | closed
    message: str


class SkeletonSource(Protocol):
    exhausted: bool  # nothing more will come
    exhausted_reason: str
    refreshable: bool  # ``more`` has nothing left, but a (costly) ``refresh`` round can make more
    touch: dict[str, tuple[int, ...]]  # per action, the argument positions it changes (for hints)

    def request(self, kind: str, *args: Any) -> int: ...

    def take(self, rid: int, timeout: float | None = None) -> SourceBatch | None: ...

    def close(self) -> None: ...


class _Batch:
    def __init__(self, rid: int, kind: str, skeletons: list[Skeleton], status: str, message: str) -> None:
        self.request, self.kind, self.skeletons, self.status, self.message = (
            rid,
            kind,
            skeletons,
            status,
            message,
        )


class StaticSource:
    """Skeletons from an iterable (read lazily: one per ``first``/``more``; hints and deaths ignored)."""

    def __init__(self, skeletons: Iterable[Skeleton]) -> None:
        self._it: Iterator[Skeleton] = iter(skeletons)
        self._answers: dict[int, _Batch] = {}
        self._ids = 0
        self.exhausted = False
        self.exhausted_reason = "all skeletons that were given have been tried"
        self.refreshable = False
        self.immediate = True  # every answer is ready when asked: taking it never waits
        self.touch: dict[str, tuple[int, ...]] = {}

    def request(self, kind: str, *args: Any) -> int:
        self._ids += 1
        rid = self._ids
        skeletons: list[Skeleton] = []
        if kind in ("first", "more") and not self.exhausted:
            try:
                skeletons.append(next(self._it))
            except StopIteration:
                self.exhausted = True
        status = "exhausted" if self.exhausted and not skeletons else "ok"
        self._answers[rid] = _Batch(
            rid, kind, skeletons, status, self.exhausted_reason if status != "ok" else ""
        )
        return rid

    def take(self, rid: int, timeout: float | None = None) -> _Batch | None:
        return self._answers.pop(rid, None)

    def close(self) -> None:
        pass
