"""What the search tells the outside world while it runs (Rerun recording, progress, tests).

Implement any subset of :class:`SearchObserver`'s methods on an object and pass it as ``observer=``;
missing methods are skipped, and with no observer the search makes no calls at all. Calls come from the
search's own thread, in order; node ids are stable ints (0 is the root), assigned in creation order.
An observer must not raise: an exception is logged once and that method is switched off.
"""

from __future__ import annotations

import logging
from typing import Any, Protocol

log = logging.getLogger(__name__)

EVENTS = (
    "on_node_added",
    "on_visit",
    "on_backup",
    "on_iteration",
    "on_skeleton_added",
    "on_failure",
    "on_improved",
)


class SearchObserver(Protocol):
    def on_node_added(self, node_id: int, parent_id: int | None, kind: str, label: str) -> None:
        """A node joined the tree; ``kind`` is root | decision | transition | success | failure."""

    def on_visit(self, node_id: int, visits: int, value: float) -> None:
        """A playout passed the node (RECEIVE-VISIT); ``value`` is its mean reward so far."""

    def on_backup(self, node_id: int, visits: int, value: float) -> None:
        """A playout's reward was backed up through the node (eq. 15): its new mean."""

    def on_iteration(self, iteration: int, stats: dict[str, Any]) -> None:
        """A playout finished; ``stats`` is the same dict as :attr:`SearchResult.stats`."""

    def on_skeleton_added(self, index: int, skeleton: Any) -> None:
        """Progressive widening at the root admitted skeleton ``index`` (cost order)."""

    def on_failure(self, stream: str, reason: str) -> None:
        """A stream evaluation (or an action) failed for ``reason``."""

    def on_improved(self, cost: float, plan: Any) -> None:
        """A concrete plan cheaper than every earlier one was found (a :class:`ConcretePlan`)."""


class Notifier:
    """Calls the observer's methods that exist; a method that raises is logged and switched off."""

    def __init__(self, observer: object | None) -> None:
        self.active = observer is not None
        self._methods = {name: getattr(observer, name, None) for name in EVENTS} if observer else {}

    def __call__(self, event: str, *args: Any) -> None:
        fn = self._methods.get(event)
        if fn is None:
            return
        try:
            fn(*args)
        except Exception:
            log.exception("search observer %s failed; further %s calls are skipped", event, event)
            self._methods[event] = None
