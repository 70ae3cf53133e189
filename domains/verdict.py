"""How a plan check reads on the planner's side (``etamp validate --pybullet``'s replay, a domain package's
replay): ``VALID`` or ``INVALID``, what was checked, then one ``  - issue`` line per problem.

The independent validator (services/validator/report.py) writes the same shape from its own copy on
purpose: it shares no code with the planner's side (import contract ``validator-independent``), so a bug
here can neither hide nor fake one there.
"""

from __future__ import annotations

from collections.abc import Iterable


def verdict(ok: bool, checked: str, issues: Iterable[str] = (), *, sep: str = ": ") -> str:
    """``VALID: checked`` (``sep`` between the word and ``checked``), then the issues, one a line."""
    return "\n".join([f"{'VALID' if ok else 'INVALID'}{sep}{checked}", *(f"  - {i}" for i in issues)])
