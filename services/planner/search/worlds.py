"""Which world a stream's result belongs to: the state its evaluation sees, the digest it is cached under,
and the results an action reuses from another world (to be verified again before the action runs).

The domain model may narrow a stream's world (PDDLStream's ``:fluents``: an IK planned around the blocks
is the same question whether or not a block was cleaned, so near-copies of a skeleton share it), or say it
has none (a function of its inputs alone, shared across states); by default it is the whole state.
"""

from __future__ import annotations

from typing import Any

from ..domain_model import DomainModel
from ..skeleton import ActionStep, StreamStep


class StreamWorlds:
    def __init__(self, model: DomainModel) -> None:
        self.model = model

    def where(self, stream: str, state: Any, state_digest: str) -> tuple[Any, str]:
        """The state a stream's evaluation sees, and the digest its results are cached under: none at all
        for a stream the model says is a function of its inputs; the digest of only what the stream reads
        where the model says so."""
        dependent = getattr(self.model, "state_dependent", None)
        if dependent is not None and not dependent(stream):
            return None, "-"
        narrow = getattr(self.model, "stream_key", None)
        if narrow is not None:
            return state, narrow(stream, state)
        return state, state_digest

    def world_key(self, stream: str, state: Any, state_digest: str) -> str:
        """What ``stream``'s results depend on besides their inputs (the model may narrow it: what the
        stream reads, or the bodies' poses and not the robot's own configuration); by default the whole
        state."""
        narrow = getattr(self.model, "stream_key", None)
        if narrow is not None:
            return str(narrow(stream, state))
        key = getattr(self.model, "world_key", None)
        return state_digest if key is None else key(state)

    def reused(
        self, action: ActionStep, origins: dict[str, Any], state: Any, state_digest: str
    ) -> list[tuple[StreamStep, Any, str]]:
        """Stream results this action uses that were computed in another world (each stream step once),
        with the world they are checked in now."""
        out: list[tuple[StreamStep, Any, str]] = []
        dependent = getattr(self.model, "state_dependent", None)
        for x in action.args:
            origin = origins.get(x)
            if origin is None or any(o[0] is origin[0] for o in out):
                continue
            if dependent is not None and not dependent(origin[0].stream):
                continue
            world = self.world_key(origin[0].stream, state, state_digest)
            if origin[2] != world:
                out.append((origin[0], origin[1], world))
        return out
