"""The recording's own thread: slow logging (meshes, forward kinematics of every plan frame: tens of
milliseconds) runs there, in the order it was asked for, so the search never waits on it."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

Task = Callable[[], None]
OnError = Callable[[str, BaseException], None]  # (verb, exception): a task's failure, reported not raised


class TaskQueue:
    """Run tasks in order on one daemon thread started by the first :meth:`submit` (or at once, in the
    caller's thread, when ``background=False``). A task that raises is reported to ``on_error`` with its
    verb and the queue goes on."""

    def __init__(self, name: str, on_error: OnError, *, background: bool = True) -> None:
        self._name = name
        self._on_error = on_error
        self._background = background
        self._tasks: queue.Queue[tuple[str, Task] | None] = queue.Queue()
        self._thread: threading.Thread | None = None

    def submit(self, verb: str, task: Task) -> None:
        if not self._background:
            try:
                task()
            except Exception as exc:
                self._on_error(verb, exc)
            return
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
            self._thread.start()
        self._tasks.put((verb, task))

    def _run(self) -> None:
        while (item := self._tasks.get()) is not None:
            verb, task = item
            try:
                task()
            except Exception as exc:
                self._on_error(verb, exc)
            finally:
                self._tasks.task_done()
        self._tasks.task_done()

    def wait(self) -> None:
        """Block until every task submitted so far has run."""
        if self._thread is not None:
            self._tasks.join()

    def stop(self, timeout_s: float) -> bool:
        """Run what is queued, then end the thread; False when it was still busy after ``timeout_s``."""
        if self._thread is None:
            return True
        self._tasks.put(None)
        self._thread.join(timeout=timeout_s)
        return not self._thread.is_alive()
