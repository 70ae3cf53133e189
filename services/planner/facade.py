"""The planner's one entry for most callers, beside the explicit API (as OMPL's ``SimpleSetup`` beside its
planners): :func:`plan` runs the skeleton stage and the tree search together and returns the search's
result with the skeletons it searched.

Example, the toy family in this process::

    from domains.toy.model import ToyModel
    from domains.toy.problem import make_world, pddl_texts
    from domains.toy.streams import make_evaluate
    from services.planner import plan
    from services.planner.in_process import InProcessEvaluator
    from services.planner.skeletons import SymbolicTask

    world = make_world(2)
    task = SymbolicTask.from_texts(*pddl_texts(world), name="toy-2")
    with InProcessEvaluator(make_evaluate(world)) as evaluator:
        result = plan(task, ToyModel(world), evaluator, k=10, budget_s=5.0, seed=0)
    print(result.status, result.cost, result.skeleton, result.reason)

The same, spelled out (for callers who need control over each stage)::

    producer = SkeletonProducer(task, k=10, fresh_streams=[...], budget_s=5.0).start()  # Alg. 2, on demand
    result = Search(producer, model, evaluator, SearchConfig(budget_s=5.0, seed=0)).run()  # Alg. 3-8
    producer.close()

The skeleton stage (:mod:`services.planner.skeletons`) and the search (:mod:`services.planner.search`) stay
usable on their own; :func:`services.planner.skeletons.top_k_skeletons` is the batch top-k.
"""

from __future__ import annotations

import threading
from typing import Any, Literal

from services.planner.domain_model import DomainModel
from services.planner.evaluation import StreamEvaluator
from services.planner.search import Search, SearchConfig, SearchObserver, SearchResult
from services.planner.skeletons import SymbolicTask
from services.planner.skeletons.producer import SkeletonProducer


def start_skeletons(
    task: SymbolicTask,
    model: DomainModel,
    *,
    k: int = 50,
    budget_s: float,
    planner: str = "auto",
    max_skeletons: int | None = None,
) -> SkeletonProducer:
    """The skeleton stage, started: a producer planning in its own thread until its search ends or
    ``budget_s`` passes; once the plain expansion is exhausted it refreshes the outputs of the model's
    continuous decision streams. Pass it to :func:`plan` as ``skeletons=`` to overlap it with setting up
    the evaluator (building worlds, binding workers): it plans the first skeleton from the start (the
    search's first request takes it)."""
    fresh = [s.name for s in task.streams if model.decision_kind(s.name) == "continuous"]
    return SkeletonProducer(
        task, k=k, planner=planner, max_skeletons=max_skeletons, fresh_streams=fresh, budget_s=budget_s
    ).start(first=True)


def plan(
    task: SymbolicTask,
    model: DomainModel,
    evaluator: StreamEvaluator,
    *,
    k: int = 50,
    budget_s: float,
    seed: int = 0,
    stop: Literal["first", "budget"] = "first",
    planner: str = "auto",
    max_skeletons: int | None = None,
    in_flight: int = 1,
    directed: bool = True,
    root_widening: Literal["work", "visits"] = "work",
    observer: SearchObserver | None = None,
    cancel: threading.Event | None = None,
    skeletons: SkeletonProducer | None = None,
) -> SearchResult:
    """Plan ``task`` within ``budget_s``: top-k skeletons on demand (``k`` per batch, ``planner`` auto,
    symk, kstar or greedy; at most ``max_skeletons`` in all) searched by one PW-UCT tree whose streams
    ``evaluator`` evaluates (the caller owns and closes it). A planning failure is a result (status
    ``failed`` with a ``reason``), never an exception; bad arguments raise ``ValueError``.

    ``stop="first"`` returns the first concrete plan, ``"budget"`` keeps improving it until the budget
    ends. ``in_flight`` playouts run at once (0: the evaluator's capacity); with 1 and a ``seed`` the same
    task gives the same plan. ``directed``: failures that name their blockers steer the skeleton choice.
    ``root_widening``: what the root's progressive widening counts (see :class:`SearchConfig`).
    ``observer`` sees the tree grow (:class:`~services.planner.search.SearchObserver`); ``cancel`` stops
    the search (status ``cancelled``, the best plan kept). ``skeletons``: a producer from
    :func:`start_skeletons` to use instead of starting one (``k``, ``planner`` and ``max_skeletons`` then
    are the producer's); either way it is closed when the search ends.

    The result carries the skeletons the search admitted (``result.searched``, ``result.skeleton`` for the
    plan's) and what the skeleton stage did (``result.skeleton_stage``).
    """
    config = SearchConfig(
        budget_s=budget_s,
        stop=stop,
        seed=seed,
        in_flight=in_flight,
        directed=directed,
        root_widening=root_widening,
    )
    config.validate()  # before the skeleton stage starts: bad arguments start nothing
    producer = (
        skeletons
        if skeletons is not None
        else start_skeletons(
            task, model, k=k, budget_s=budget_s, planner=planner, max_skeletons=max_skeletons
        )
    )
    try:
        search = Search(producer, model, evaluator, config, observer, cancel)
        result = search.run()
    finally:
        producer.close()
    result.skeleton_stage = skeleton_stage_stats(producer, search)
    return result


def skeleton_stage_stats(producer: SkeletonProducer, search: Search) -> dict[str, Any]:
    """What the skeleton producer did for a search: when the first skeleton came, which planner, how much."""
    return {
        "planner": producer.planner or producer.requested_planner,
        "first_skeleton_s": producer.stats["first_skeleton_s"],
        "produced": producer.produced,
        "count": producer.produced,
        "level": producer.stats["levels"],
        "planner_calls": producer.stats["planner_calls"],
        "planner_s": producer.stats["planner_s"],
        "exhausted": producer.exhausted_reason or None,
        "dead": [f"{s}({', '.join(i)}): {r}" for (s, i), r in producer.dead.items()],
        "hints": [str(h) for h in producer.hints],
        "requests": search.source_log,
    }
