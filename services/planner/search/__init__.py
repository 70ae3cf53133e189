"""The extended decision tree and PW-UCT search (paper Sec. V, Alg. 3-8, eq. 13-15).

``search(skeletons, model, evaluator, config)`` binds the skeletons' optimistic objects to concrete values
by Monte-Carlo tree search over one extended tree: the root decides among skeletons (admitted lazily,
in cost order, under progressive widening), each skeleton's levels alternate decision nodes (free
generator streams: continuous or discrete) and transition nodes (the other streams and the actions up to
the next decision). Stream evaluations go through a :class:`StreamEvaluator` (asynchronous), are cached
across skeletons, and many playouts may be in flight.

Example::

    from services.planner.in_process import InProcessEvaluator
    from services.planner.search import SearchConfig, search
    with InProcessEvaluator(evaluate) as ev:
        result = search(skeletons, model, ev, SearchConfig(budget_s=5, seed=1))
    print(result.status, result.cost, result.reason)
"""

from .config import SearchConfig
from .engine import Search, search
from .observer import SearchObserver
from .result import ConcretePlan, ConcreteStep, SearchResult, SkeletonReport
from .reward import reward

__all__ = [
    "ConcretePlan",
    "ConcreteStep",
    "Search",
    "SearchConfig",
    "SearchObserver",
    "SearchResult",
    "SkeletonReport",
    "reward",
    "search",
]
