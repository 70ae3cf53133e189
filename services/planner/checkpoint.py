"""Stopping long in-process loops (expansion, relaxed closure, grounding) at a deadline or on request.

The skeleton stage's Python loops grow with the task: a problem with thousands of objects can spend a
minute in one delete-relaxed fixpoint or one grounding, long past the job's budget or its cancel. A
:class:`Checkpoint` is called in those loops; every ``every`` calls it looks at the clock and the stop
flag and raises :class:`Interrupted`, which the skeleton producer turns into a ``timeout`` (or ``closed``)
answer. Calling it costs a counter increment; the clock is read once per ``every`` calls.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Literal


class Interrupted(Exception):
    """A loop stopped by its checkpoint: ``why`` is ``budget`` (the deadline passed) or ``closed``."""

    def __init__(self, why: Literal["budget", "closed"]) -> None:
        super().__init__("the deadline passed" if why == "budget" else "stopped on request")
        self.why: Literal["budget", "closed"] = why


class Checkpoint:
    """``check()`` in a hot loop: raises :class:`Interrupted` once ``deadline`` (``time.perf_counter()``
    seconds) has passed or ``stopped()`` is true, looking every ``every`` calls."""

    def __init__(
        self,
        deadline: float | None = None,
        stopped: Callable[[], bool] | None = None,
        *,
        every: int = 256,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.deadline = deadline
        self.stopped = stopped
        self.every = max(1, every)
        self.clock = clock
        self._calls = 0

    def __call__(self) -> None:
        self._calls += 1
        if self._calls % self.every == 0:
            self.now()

    def now(self) -> None:
        """Look at once (between stages, where no loop counts)."""
        if self.stopped is not None and self.stopped():
            raise Interrupted("closed")
        if self.deadline is not None and self.clock() >= self.deadline:
            raise Interrupted("budget")


def never() -> None:
    """The checkpoint of a loop nobody stops."""
