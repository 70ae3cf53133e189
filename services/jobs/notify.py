"""Signals between the processes that share a job store: new jobs, cancels and job events.

Three channels: ``jobs`` (a job became claimable: wake the idle coordinators), ``cancel`` (``{"job": id}``:
its coordinator stops it now rather than at its next lease renewal) and ``events`` (``{"job", "kind",
"data"}``: state changes and progress, which every API process hands to its server-sent-event streams, so
SSE works whichever coordinator runs the job). Signals are hints: each one's durable truth is in the store
(the queue, the ``cancel_requested`` flag, the job's state), so a signal lost while a connection was down
costs latency, never correctness: coordinators poll the queue and re-read cancels at each lease renewal,
and event streams re-read the job when they hear nothing.

``LocalNotifier`` delivers within one process (the SQLite store); ``PostgresNotifier`` uses PostgreSQL's
LISTEN/NOTIFY on a dedicated connection that is re-opened when it drops.
"""

from __future__ import annotations

import collections
import contextlib
import json
import logging
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, Literal

log = logging.getLogger(__name__)

Channel = Literal["jobs", "cancel", "events"]
CHANNELS: tuple[Channel, ...] = ("jobs", "cancel", "events")
# what a handler can listen to: the channels, and the notifier's own signal that signals may have been lost
Signal = Channel | Literal["reconnected"]
Handler = Callable[[dict[str, Any]], None]
PG_CHANNEL_PREFIX = "etamp_"
# PostgreSQL refuses NOTIFY payloads of 8000 bytes or more; a bigger event travels without its data
MAX_PAYLOAD = 7900


class Notifier(ABC):
    def __init__(self) -> None:
        self._handlers: dict[str, list[Handler]] = collections.defaultdict(list)
        self._lock = threading.Lock()

    def subscribe(self, channel: Signal, handler: Handler) -> Callable[[], None]:
        """Call ``handler(payload)`` for each signal on ``channel`` (on a notifier thread: keep it short).
        Returns the function that unsubscribes. Channel ``reconnected`` fires after a lost connection came
        back (signals may have been missed)."""
        with self._lock:
            self._handlers[channel].append(handler)

        def unsubscribe() -> None:
            with self._lock:
                if handler in self._handlers[channel]:
                    self._handlers[channel].remove(handler)

        return unsubscribe

    def _deliver(self, channel: str, payload: dict[str, Any]) -> None:
        with self._lock:
            handlers = list(self._handlers.get(channel, ()))
        for handler in handlers:
            try:
                handler(payload)
            except Exception:  # one bad handler must not starve the others
                log.exception("handler of the %s channel failed on %r", channel, payload)

    @abstractmethod
    def publish(self, channel: Channel, payload: dict[str, Any]) -> None:
        """Send a signal; never raises (a signal is a hint, the store holds the truth)."""

    def event(self, job_id: str, kind: str, data: dict[str, Any], *, event_id: int | None = None) -> None:
        """A job event for every API process's streams; ``event_id``: the seq of a stored record the event
        carries (a progress sample: SSE ``id:``, so a client resumes with ``Last-Event-ID``)."""
        payload: dict[str, Any] = {"job": job_id, "kind": kind, "data": data}
        if event_id is not None:
            payload["id"] = event_id
        self.publish("events", payload)

    def close(self) -> None:
        with self._lock:
            self._handlers.clear()


class LocalNotifier(Notifier):
    """Delivery within this process, synchronously on the publisher's thread."""

    def publish(self, channel: Channel, payload: dict[str, Any]) -> None:
        self._deliver(channel, payload)


class PostgresNotifier(Notifier):
    """LISTEN/NOTIFY. ``connect()`` makes a new autocommit connection (the store's factory); ``send(channel,
    text)`` sends one NOTIFY through the store's pool. The listener starts with the first subscription."""

    def __init__(self, connect: Callable[[], Any], send: Callable[[str, str], None]) -> None:
        super().__init__()
        self._connect = connect
        self._send = send
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._conn: Any | None = None
        self._listening = threading.Event()

    def subscribe(self, channel: Signal, handler: Handler) -> Callable[[], None]:
        unsubscribe = super().subscribe(channel, handler)
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._listen, name="etamp-pg-listen", daemon=True)
                self._thread.start()
        self._listening.wait(10.0)  # signals sent after subscribe() returns are heard (if the database is up)
        return unsubscribe

    def publish(self, channel: Channel, payload: dict[str, Any]) -> None:
        text = json.dumps(payload, separators=(",", ":"), default=str)
        if len(text.encode()) > MAX_PAYLOAD:
            slim = {k: v for k, v in payload.items() if k != "data"}
            slim["truncated"] = True
            text = json.dumps(slim, separators=(",", ":"), default=str)
        try:
            self._send(PG_CHANNEL_PREFIX + channel, text)
        except Exception as exc:
            log.warning("could not send a %s signal (%s); the store still holds the change", channel, exc)

    def _listen(self) -> None:
        backoff = 0.2
        first = True
        while not self._stop.is_set():
            try:
                conn = self._connect()
            except Exception as exc:
                log.warning(
                    "listening for job signals: cannot connect (%s); retrying in %.1f s", exc, backoff
                )
                self._stop.wait(backoff)
                backoff = min(5.0, backoff * 2)
                continue
            self._conn = conn
            try:
                for channel in CHANNELS:
                    conn.execute(f"LISTEN {PG_CHANNEL_PREFIX}{channel}")
                self._listening.set()
                backoff = 0.2
                if not first:
                    log.info("listening for job signals again")
                    self._deliver("reconnected", {})
                first = False
                while not self._stop.is_set():
                    for note in conn.notifies(timeout=0.5):
                        self._on_note(note.channel, note.payload)
            except Exception as exc:
                if self._stop.is_set():
                    break
                log.warning("the job-signal connection dropped (%s); reconnecting", exc)
                time.sleep(0.1)
            finally:
                self._conn = None
                with contextlib.suppress(Exception):
                    conn.close()

    def _on_note(self, channel: str, text: str) -> None:
        try:
            payload = json.loads(text)
        except ValueError:
            log.warning("ignoring a malformed signal on %s: %.200r", channel, text)
            return
        if isinstance(payload, dict):
            self._deliver(channel.removeprefix(PG_CHANNEL_PREFIX), payload)

    def close(self) -> None:
        self._stop.set()
        thread = self._thread
        if thread is not None:
            thread.join(3.0)
        super().close()
