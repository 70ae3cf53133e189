"""The recording's task queue: order, error reporting, waiting, stopping (with and without a stuck task)."""

from __future__ import annotations

import threading

from services.recording.tasks import TaskQueue


def _queue(background: bool = True) -> tuple[TaskQueue, list[tuple[str, str]]]:
    errors: list[tuple[str, str]] = []
    tasks = TaskQueue("test-tasks", lambda verb, exc: errors.append((verb, str(exc))), background=background)
    return tasks, errors


def _boom() -> None:
    raise ValueError("no mesh")


def test_tasks_run_in_order_on_their_own_thread_and_a_failure_is_reported():
    tasks, errors = _queue()
    ran: list[tuple[int, str]] = []
    for i in range(50):
        tasks.submit("plan", lambda i=i: ran.append((i, threading.current_thread().name)))
        if i == 10:
            tasks.submit("world", _boom)
    tasks.wait()
    assert [i for i, _ in ran] == list(range(50)) and errors == [("world", "no mesh")]
    assert {name for _, name in ran} != {threading.current_thread().name}
    assert tasks.stop(timeout_s=30)


def test_in_the_callers_thread_without_background():
    tasks, errors = _queue(background=False)
    ran: list[str] = []
    tasks.submit("plan", lambda: ran.append(threading.current_thread().name))
    tasks.submit("world", _boom)
    assert ran == [threading.current_thread().name] and errors == [("world", "no mesh")]
    tasks.wait()
    assert tasks.stop(timeout_s=0)


def test_stop_runs_what_is_queued_then_drops_later_submissions():
    tasks, _ = _queue()
    ran: list[int] = []
    for i in range(20):
        tasks.submit("plan", lambda i=i: ran.append(i))
    assert tasks.stop(timeout_s=30) and ran == list(range(20))
    tasks.submit("plan", lambda: ran.append(99))
    tasks.wait()
    assert ran == list(range(20))


def test_stop_gives_up_on_a_stuck_task_and_drops_what_had_not_started():
    tasks, _ = _queue()
    started, release = threading.Event(), threading.Event()
    ran: list[str] = []
    tasks.submit("world", lambda: (started.set(), release.wait()))
    tasks.submit("plan", lambda: ran.append("plan"))
    assert started.wait(timeout=30)
    assert not tasks.stop(timeout_s=0)
    release.set()
    tasks.wait()
    assert ran == []
