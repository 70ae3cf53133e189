"""The recording's own thread: slow logging (meshes, forward kinematics of every plan frame: tens of
milliseconds) runs there, in the order it was asked for, so the search never waits on it."""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import wait as wait_for

Task = Callable[[], None]
OnError = Callable[[str, BaseException], None]  # (verb, exception): a task's failure, reported not raised


class TaskQueue:
    """Run tasks in order on one thread, started by the first :meth:`submit` (or at once, in the caller's
    thread, when ``background=False``). A task that raises is reported to ``on_error`` with its verb and
    the queue goes on.

    A one-worker :class:`ThreadPoolExecutor`: one worker runs its queue in submission order. Its thread is
    joined when the interpreter exits (it is no daemon), so :meth:`stop` drops what had not started when
    it gives up: an exit then waits for the one task running, never for the whole queue."""

    def __init__(self, name: str, on_error: OnError, *, background: bool = True) -> None:
        self._on_error = on_error
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name) if background else None
        self._last: Future[None] | None = None  # the newest task: when it is done, all before it are
        self._stopped = False
        self._gave_up = False  # stop timed out: tasks that start later return at once
        self._lock = threading.Lock()  # submit (the search's thread) against stop (maybe another)

    def submit(self, verb: str, task: Task) -> None:
        """Queue ``task``; after :meth:`stop` it is dropped (the recording is closed)."""
        if self._pool is None:
            self._run(verb, task)
            return
        with self._lock:
            if not self._stopped:
                self._last = self._pool.submit(self._run, verb, task)

    def _run(self, verb: str, task: Task) -> None:
        if self._gave_up:
            return
        try:
            task()
        except Exception as exc:
            self._on_error(verb, exc)

    def wait(self) -> None:
        """Block until every task submitted so far has run."""
        last = self._last
        if last is not None:
            wait_for([last])

    def stop(self, timeout_s: float) -> bool:
        """Run what is queued, then end the thread; False when it was still busy after ``timeout_s`` (what
        had not started then is dropped)."""
        if self._pool is None:
            return True
        with self._lock:
            self._stopped = True
            last = self._last
        self._pool.shutdown(wait=False)  # the thread ends once the queue is empty
        if last is None or wait_for([last], timeout=timeout_s).done:
            return True
        self._gave_up = True
        return False
