"""What the search needs to know about a task family beyond its PDDL: the concrete semantics.

A family (``domains/<family>``) implements :class:`DomainModel` in pure Python (no pybullet), so the
coordinator can run the search without a simulator: it applies actions to the world state (RECEIVE-VISIT
in Alg. 6), tells decision streams from transition streams (Table II), and measures distances between
candidate decisions (Voronoi sampling).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal, Protocol

DecisionKind = Literal["continuous", "discrete"]


class DomainModel(Protocol):
    def initial_state(self) -> Any:
        """The world state at the root (JSON-able: body poses, robot configuration, what is held)."""
        ...

    def initial_values(self) -> dict[str, Any]:
        """Concrete values of the original objects that streams and actions consume (e.g. initial poses)."""
        ...

    def decision_kind(self, stream: str) -> DecisionKind | None:
        """``continuous`` or ``discrete`` for free-generator streams (decision nodes), else ``None``."""
        ...

    def discrete_choices(self, stream: str, inputs: Sequence[Any], state: Any) -> Sequence[Any]:
        """The whole output space of a discrete decision stream; each choice is one output tuple."""
        ...

    def distance(self, stream: str, a: Sequence[Any], b: Sequence[Any]) -> float:
        """Distance between two output tuples of a continuous decision stream."""
        ...

    def apply_action(self, state: Any, action: str, args: Sequence[Any]) -> Any:
        """The state after ``action`` with concrete ``args`` (in the PDDL parameter order); pure,
        no copies shared."""
        ...
