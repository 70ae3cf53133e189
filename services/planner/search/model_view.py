"""What the search asks the domain model again and again, answered once: a stream's decision kind, the
concrete value of an object a skeleton names, a discrete decision's output space (cached on its node)."""

from __future__ import annotations

from typing import Any

from ..domain_model import DomainModel
from ..skeleton import StreamStep, is_optimistic
from .tree import Node


class ModelView:
    def __init__(self, model: DomainModel) -> None:
        self.model = model
        self._values = dict(model.initial_values())
        self._decision_kinds: dict[str, Any] = {}

    def kind(self, stream: str) -> Any:
        """``stream``'s decision kind (None: not a decision; "continuous" or "discrete"), asked once."""
        if stream not in self._decision_kinds:
            self._decision_kinds[stream] = self.model.decision_kind(stream)
        return self._decision_kinds[stream]

    def value(self, name: str, bindings: dict[str, Any]) -> Any:
        """The concrete value of ``name`` on a path: a placeholder's binding, an original object's value
        (the object's name itself where the model gives none)."""
        if is_optimistic(name):
            return bindings[name]
        return self._values.get(name, name)

    def choices(self, node: Node, step: StreamStep) -> list[Any]:
        """A discrete decision's whole output space, asked of the model once per node."""
        if node.choices is None:
            inputs = tuple(self.value(n, node.bindings) for n in step.inputs)
            try:
                node.choices = [list(c) for c in self.model.discrete_choices(step.stream, inputs, node.state)]
            except Exception as exc:  # a model bug fails this decision, with its cause, not the search
                node.choices = []
                node.reason = f"discrete_choices raised {type(exc).__name__}: {exc}"
        return node.choices
