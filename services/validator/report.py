"""What the validator found: one :class:`Issue` per problem, each naming where (action, time step) and what
(the two objects involved), and the :class:`Report` that ``etamp validate`` prints."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any


@dataclass(frozen=True)
class Issue:
    """``action``/``name``: the action's index and name (None for the scene or the goal); ``step``: the dense
    state within that action's trajectory (0 = its first waypoint); ``objects``: what is involved, e.g.
    ``("panda_hand", "body1")``; ``kind``: a short tag (collision, joint-limit, floor, continuity, grasp,
    placement, held, order, visibility, goal, plan)."""

    kind: str
    message: str
    action: int | None = None
    name: str | None = None
    step: int | None = None
    objects: tuple[str, ...] = ()

    def where(self) -> str:
        if self.action is None:
            return self.name or "plan"
        at = f"action {self.action} {self.name}"
        return at if self.step is None else f"{at}, step {self.step}"

    def text(self) -> str:
        return f"{self.where()}: {self.message}"


@dataclass
class Report:
    ok: bool = True
    issues: list[Issue] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    actions: int = 0
    states_checked: int = 0
    step: float = 0.01
    goal: list[list[str]] = field(default_factory=list)
    elapsed_s: float = 0.0
    checker: str = "independent (FCL + URDF kinematics)"

    def add(self, issue: Issue) -> None:
        self.ok = False
        self.issues.append(issue)

    @property
    def first_issue(self) -> str:
        return self.issues[0].text() if self.issues else ""

    def text(self) -> str:
        # The planner's side writes the same shape (domains/verdict.py). This copy stays on purpose: the
        # validator is the independent check and shares no code with the planner (contract
        # validator-independent), so a bug there can neither hide nor fake one here.
        head = "VALID" if self.ok else "INVALID"
        lines = [
            f"{head}: {self.actions} actions, {self.states_checked} states checked at {self.step} rad/m steps"
        ]
        if self.ok:
            lines.append(f"  goal reached: {self.goal}")
        lines += [f"  - {i.text()}" for i in self.issues]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "actions": self.actions,
            "states_checked": self.states_checked,
            "step": self.step,
            "goal": self.goal,
            "elapsed_s": self.elapsed_s,
            "checker": self.checker,
            "notes": self.notes,
            "issues": [{**asdict(i), "objects": list(i.objects), "text": i.text()} for i in self.issues],
        }
