"""The skeleton source's side of the search: what was asked, the answers taken in, the skeletons waiting
to be admitted at the root.

Requests are answered in the order asked and taken oldest first. When an answer is waited for follows
:mod:`.admission`: the deterministic mode (one playout in flight) waits only when it cannot go on without
it or its patience (counted work) is up, so what is admitted when never depends on how fast the source
answered; otherwise answers are taken as they come and waited for only when no live skeleton is left.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from ..skeleton import Skeleton
from .admission import RootWork
from .cache import EvalCache
from .source import SkeletonSource, SourceBatch

log = logging.getLogger(__name__)

LOW_WATER = 2  # ask the source for the next batch once fewer skeletons than this wait to be admitted
REFRESH_PATIENCE = 400  # evaluations (see SkeletonFeed._refresh_due)


class SkeletonFeed:
    def __init__(
        self,
        source: SkeletonSource,
        root_work: RootWork,
        cache: EvalCache,
        *,
        deterministic: bool,
        poll_s: float,
        interrupted: Callable[[], bool],
        elapsed: Callable[[], float],
        dead_reason: Callable[[Skeleton], str | None],
        pick: Callable[[list[tuple[int, Skeleton]]], int],
    ) -> None:
        self.source = source
        self.root_work = root_work
        self.cache = cache  # its evaluation count paces refresh rounds
        self.deterministic = deterministic  # answers are taken in the order asked, waiting for each
        self.poll_s = poll_s  # a wait for an answer looks at the budget and cancel this often
        self.interrupted = interrupted  # cancelled or out of budget: stop waiting
        self.elapsed = elapsed
        self.dead_reason = dead_reason  # why a skeleton can never succeed (see .failure_hints), else None
        self.pick = pick  # which pending skeleton to admit next (see .failure_hints)
        self.pending: list[tuple[int, Skeleton]] = []  # answered, not yet admitted: (arrival, skeleton)
        self.arrivals = 0
        # requests asked and not yet taken, in order: (request id, kind, the root's work when asked)
        self.outstanding: deque[tuple[int, str, int]] = deque()
        self.waiting_s = 0.0  # time spent waiting for the skeleton source
        self.unsolvable: str | None = None  # the source proved that no skeleton can work, and why
        self._refreshable_at: int | None = None
        self.log: list[dict[str, Any]] = []  # what every answer brought (for the job's statistics)

    def ask(self, kind: str, *args: Any) -> None:
        self.outstanding.append((self.source.request(kind, *args), kind, self.root_work.work))

    def _asking(self, kind: str) -> bool:
        return any(k == kind for _, k, _ in self.outstanding)

    def widen(self, stuck: bool) -> bool:
        """Is a skeleton ready to be admitted? Takes the answers in, and asks for more when nothing is left
        to admit (or soon: asking ahead). ``stuck``: no skeleton at the root can still succeed."""
        self._sync(stuck)
        while not self.pending and not self.source.exhausted and not self.outstanding:
            kind = "more"
            if self.source.refreshable:
                # a refresh round grows the task several times: only when the search is stuck or
                # patience is up
                if not (stuck or self.cache.evaluations >= self._refresh_due()):
                    return False
                kind = "refresh"
            self.ask(kind)
            self._sync(stuck)
            if not stuck or self.interrupted():  # an empty answer: ask again when stuck, else later
                break
        if (
            len(self.pending) < LOW_WATER
            and len(self.log) > 1  # not on the first skeleton alone: its failures may ask for hints
            and not self.source.exhausted
            and not self.source.refreshable
            and not self._asking("more")
        ):
            self.ask("more")
        return bool(self.pending)

    def take(self) -> Skeleton:
        """The pending skeleton to admit next (see :meth:`widen`: one is ready)."""
        return self.pending.pop(self.pick(self.pending))[1]

    def drop_dead(self) -> None:
        """Forget the pending skeletons that can never succeed."""
        self.pending = [(i, sk) for i, sk in self.pending if self.dead_reason(sk) is None]

    @property
    def idle(self) -> bool:
        """Nothing asked, nothing pending, and the source has nothing more."""
        return not self.outstanding and not self.pending and self.source.exhausted

    def _sync(self, stuck: bool) -> None:
        """Take the outstanding answers, oldest first (see :mod:`.admission`). The deterministic mode waits
        for the oldest answer when it cannot go on without it (``stuck``: no live skeleton) or when its
        patience is up, and otherwise does not look: what it admits depends on what it asked and on counted
        work, never on how fast the source answered. Otherwise it takes the answers that are in, and waits
        only when stuck."""
        while self.outstanding and not self.interrupted():
            rid, _kind, asked_at = self.outstanding[0]
            if self.deterministic:
                # a source whose answers are ready when asked (a list) is taken at once: that never waits
                block = stuck or self.root_work.due(asked_at) or getattr(self.source, "immediate", False)
                if not block:
                    return
            else:
                block = stuck
            started = time.monotonic()
            batch = self.source.take(rid, timeout=self.poll_s if block else 0.0)
            if block:
                self.waiting_s += time.monotonic() - started
            if batch is None:
                if not block:
                    return
                continue
            self.outstanding.popleft()
            self._receive(batch)

    def _receive(self, batch: SourceBatch) -> None:
        fresh = [sk for sk in batch.skeletons if self.dead_reason(sk) is None]
        for sk in fresh:
            self.pending.append((self.arrivals, sk))
            self.arrivals += 1
        self.log.append(
            {
                "kind": batch.kind,
                "status": batch.status,
                "skeletons": len(batch.skeletons),
                "at_s": round(self.elapsed(), 4),
                "message": batch.message[:300],
            }
        )
        if batch.status == "unsolvable":
            self.unsolvable = batch.message
        elif batch.status in ("error", "timeout"):
            log.warning("skeleton source: %s request %s: %s", batch.kind, batch.status, batch.message)

    def _refresh_due(self) -> int:
        """Evaluations after which a refresh round is asked for: twice as many as when the plain expansion's
        skeletons ran out, plus REFRESH_PATIENCE (deterministic: counted in the search's own work)."""
        if self._refreshable_at is None:
            self._refreshable_at = self.cache.evaluations
        return 2 * self._refreshable_at + REFRESH_PATIENCE
