"""Progress events from the job threads to server-sent-event subscribers on the event loop.

Job threads call ``EventHub.publish`` (thread-safe); each subscriber owns a small buffer on the loop.
A slow client loses old *progress* events (the newest one always stays), never a state change or the end.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import threading
from dataclasses import dataclass
from typing import Any, Literal

log = logging.getLogger(__name__)

EventKind = Literal["progress", "state", "end", "closed"]  # closed: the service is stopping
BUFFER = 64


@dataclass(frozen=True)
class Event:
    kind: EventKind
    data: dict[str, Any]
    id: int | None = None  # progress events that carry a stored sample: its seq (SSE Last-Event-ID)


class Subscription:
    """One client's buffer; lives on the event loop (only touched from the loop thread)."""

    def __init__(self, hub: EventHub, job_id: str) -> None:
        self.hub = hub
        self.job_id = job_id
        self._events: collections.deque[Event] = collections.deque()
        self._ready = asyncio.Event()

    def _push(self, event: Event) -> None:
        if event.kind == "progress" and len(self._events) >= BUFFER:
            # drop the oldest progress event; keep state changes and the end
            for i, old in enumerate(self._events):
                if old.kind == "progress":
                    del self._events[i]
                    break
        self._events.append(event)
        self._ready.set()

    async def get(self, timeout: float | None = None) -> Event | None:
        """The next event, or None after ``timeout`` seconds without one."""
        while not self._events:
            self._ready.clear()
            try:
                await asyncio.wait_for(self._ready.wait(), timeout)
            except TimeoutError:
                return None
        return self._events.popleft()

    def close(self) -> None:
        self.hub._remove(self)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class EventHub:
    def __init__(self) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None
        self._subs: dict[str, set[Subscription]] = collections.defaultdict(set)
        self._lock = threading.Lock()

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    def subscribe(self, job_id: str) -> Subscription:
        """Call on the event loop, before reading the job's current state (so no event falls between)."""
        sub = Subscription(self, job_id)
        with self._lock:
            self._subs[job_id].add(sub)
        return sub

    def subscribers(self, job_id: str) -> int:
        with self._lock:
            return len(self._subs.get(job_id, ()))

    def publish(
        self, job_id: str, kind: EventKind, data: dict[str, Any], *, event_id: int | None = None
    ) -> None:
        """Thread-safe; never raises (a job must not fail because nobody can listen)."""
        loop = self._loop
        with self._lock:
            subs = list(self._subs.get(job_id, ()))
        if not subs or loop is None:
            return
        event = Event(kind, data, event_id)
        for sub in subs:
            try:
                loop.call_soon_threadsafe(sub._push, event)
            except RuntimeError:  # loop closed: the service is stopping
                return

    def close(self) -> None:
        """The service is stopping: end every stream now (clients reconnect),
        so none holds up the shutdown."""
        loop = self._loop
        with self._lock:
            subs = [sub for group in self._subs.values() for sub in group]
        if loop is None:
            return
        for sub in subs:
            try:
                loop.call_soon_threadsafe(sub._push, Event("closed", {}))
            except RuntimeError:  # loop closed already
                return

    def _remove(self, sub: Subscription) -> None:
        with self._lock:
            subs = self._subs.get(sub.job_id)
            if subs is not None:
                subs.discard(sub)
                if not subs:
                    del self._subs[sub.job_id]
