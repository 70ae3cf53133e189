"""What the search asks the domain model again and again, answered once: a stream's decision kind and the
concrete value of an object a skeleton names."""

from __future__ import annotations

from typing import Any

from ..domain_model import DomainModel
from ..skeleton import is_optimistic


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
