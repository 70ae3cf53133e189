"""The eTAMP algorithm, pure: PDDL/stream model, top-k skeletons, PW-UCT search. No sockets, no pybullet.

Most callers need one function, :func:`plan` (:mod:`.facade`): the skeleton stage and the tree search
together, within a time budget::

    from services.planner import plan
    result = plan(task, model, evaluator, k=50, budget_s=30.0, seed=0, stop="first")

The stages stay usable on their own: :mod:`.skeletons` (top-k skeletons, batch or on demand) and
:mod:`.search` (the extended tree search over given skeletons).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from services.planner.facade import plan

__all__ = ["plan"]


def __getattr__(name: str) -> Any:
    # imported on first use: a worker that needs only the evaluation contract does not load the search
    if name == "plan":
        from services.planner.facade import plan

        return plan
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
