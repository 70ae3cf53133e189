"""Cutting a Python call that runs past its deadline, without a thread per call.

``with deadline(seconds): ...`` registers the calling thread with one watchdog thread; past the deadline
the watchdog raises :class:`DeadlineExceeded` inside that thread (``PyThreadState_SetAsyncExc``), which
unwinds the call at its next Python instruction: a loop that never ends, a sampler that never succeeds.
A call blocked inside C code (a ``time.sleep``, a solver's native loop) is cut when it returns to Python.

The watchdog fires at most once per registration and forgets it under the same lock under which the
caller unregisters, so the exception never reaches a thread after its deadline block has ended: a caller
that ends just as it fires clears the pending exception, or catches it around the block (it escapes
only as ``DeadlineExceeded``, a ``BaseException``, so a stream's own ``except Exception`` does not
swallow it).
"""

from __future__ import annotations

import ctypes
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from itertools import count

# two prototypes of one C function: raise an exception in a thread, or (NULL) clear a pending one
_set_async_exc = ctypes.pythonapi["PyThreadState_SetAsyncExc"]
_set_async_exc.argtypes = (ctypes.c_ulong, ctypes.py_object)
_set_async_exc.restype = ctypes.c_int
_clear_async_exc = ctypes.pythonapi["PyThreadState_SetAsyncExc"]
_clear_async_exc.argtypes = (ctypes.c_ulong, ctypes.c_void_p)
_clear_async_exc.restype = ctypes.c_int


class DeadlineExceeded(BaseException):
    """Raised inside a call that ran past its deadline."""


class _Watchdog:
    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._running: dict[int, tuple[int, float]] = {}  # token -> (thread id, deadline)
        self._tokens = count()
        self._thread: threading.Thread | None = None

    def start(self, seconds: float) -> int:
        token = next(self._tokens)
        with self._cond:
            self._running[token] = (threading.get_ident(), time.monotonic() + seconds)
            if self._thread is None:
                self._thread = threading.Thread(target=self._watch, name="etamp-deadline", daemon=True)
                self._thread.start()
            self._cond.notify()
        return token

    def stop(self, token: int) -> None:
        with self._cond:
            if self._running.pop(token, None) is None:  # it fired: drop the exception if still pending
                _clear_async_exc(threading.get_ident(), None)

    def _watch(self) -> None:
        with self._cond:
            while True:
                now = time.monotonic()
                for token, (tid, when) in list(self._running.items()):
                    if when <= now:
                        del self._running[token]
                        _set_async_exc(tid, DeadlineExceeded)
                nearest = min((when for _, when in self._running.values()), default=None)
                self._cond.wait(None if nearest is None else max(0.0, nearest - now))


_WATCHDOG = _Watchdog()


@contextmanager
def deadline(seconds: float) -> Iterator[None]:
    """Raise :class:`DeadlineExceeded` in the block once it has run ``seconds``."""
    token = _WATCHDOG.start(seconds)
    try:
        yield
    finally:
        _WATCHDOG.stop(token)
