"""Playouts in flight: each is a generator that yields a future whenever it needs a stream evaluated.

:func:`drive` keeps up to ``in_flight`` of them waiting on their futures and resumes each one when its
future is done, in one thread: only that thread touches the tree, so no locks. A future that is already
done (a cached result) is sent straight back, so a playout whose answers are all cached never waits.
A playout's visits are counted on the way down, so while it waits it is a virtual loss (a visit with
reward 0 so far) that steers the others elsewhere; with one in flight every step happens in a fixed order.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from concurrent.futures import FIRST_COMPLETED, Future, wait

from ..evaluation import EvalResult, EvaluatorUnavailable

# yields futures; returns True when it ended at a leaf, False if it stalled on children in creation, None if
# it found its path closed (nothing new below: see .closure) and ended without a leaf
Playout = Generator[Future[EvalResult], EvalResult, bool | None]


def result_of(future: Future[EvalResult]) -> EvalResult:
    try:
        return future.result()
    except EvaluatorUnavailable:
        raise  # nothing can be evaluated any more: the search ends (see Search.run)
    except Exception as exc:  # an evaluator that breaks its contract still only fails this stream
        return EvalResult(ok=False, reason=f"evaluator error {type(exc).__name__}: {exc}")


Waiting = dict[Future[EvalResult], list[Playout]]  # an unfinished future -> the playouts it will resume


def advance(playout: Playout, value: EvalResult | None, waiting: Waiting) -> str:
    """Run ``playout`` until it waits on an unfinished future (registered in ``waiting``) or ends.
    Returns "waiting", "done", "stalled" or "closed" (its path closed before a leaf)."""
    try:
        future = playout.send(value) if value is not None else next(playout)
        while future.done():
            future = playout.send(result_of(future))
    except StopIteration as stop:
        return "closed" if stop.value is None else "done" if stop.value else "stalled"
    waiting.setdefault(future, []).append(playout)
    return "waiting"


def drive(
    start: Callable[[], Playout],
    should_stop: Callable[[], str | None],
    in_flight: int,
    poll_s: Callable[[], float],
) -> str:
    """Start playouts (``start``) while fewer than ``in_flight`` wait, resume them as their futures finish,
    until ``should_stop`` gives a reason, which is returned. ``poll_s``: how long to wait for a future
    before looking at ``should_stop`` again. What is still in flight then is cancelled and closed."""
    waiting: Waiting = {}
    active = 0  # playouts waiting on a future
    while True:
        why = should_stop()
        while why is None and active < in_flight:
            outcome = advance(start(), None, waiting)
            if outcome == "waiting":
                active += 1
            elif outcome == "stalled":
                if not waiting:  # nothing in flight can unblock it: never spin on it
                    why = should_stop() or "no progress"
                break  # wait for a creation in flight to finish before starting more
            why = should_stop()
        if why is not None:
            break
        if not waiting:
            continue
        done, _ = wait(list(waiting), timeout=poll_s(), return_when=FIRST_COMPLETED)
        for future in done:
            for playout in waiting.pop(future):
                active -= 1
                if advance(playout, result_of(future), waiting) == "waiting":
                    active += 1
    # an exception (the evaluator gone) leaves this to the caller, which cancels every pending request
    for future in waiting:
        future.cancel()
    for playouts in waiting.values():
        for playout in playouts:
            playout.close()
    return why
