"""Zenoh users bound to roles: the access-control rules a router enforces for a deployment.

Zenoh's user/password authentication only says who may open a session; what a session may then do is its
access control. A router started with ``--zenoh-users`` gets these rules, so a password opens exactly one
role (``etamp certs`` makes one user per role):

- **worker** (a user named ``worker`` or ``worker-*``/``worker_*``): may hold a worker's liveliness token,
  its hello queryable and its inbox, publish results to the pools, fetch job scenes;
- **coordinator** (every other user: ``api``, ``coordinator``, ...): may watch workers, greet them, send
  them batches, read its results, serve job scenes.

Everything else is denied, so the api user's password cannot make a worker that evaluations would go to,
and a worker's password cannot greet workers or send them work (it may list them: a worker checks that its
id is free). A mesh of several routers needs rules for the routers' own links: give those routers a
``--zenoh-config`` with its own ``access_control`` (then these rules are not added).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

WORKER, COORDINATOR = "worker", "coordinator"
_WORKER_NAME = re.compile(r"worker([-_.].*)?")

TOKENS = "etamp/*/workers/*"
HELLO = "etamp/*/workers/*/eval"
INBOX = "etamp/*/workers/*/in"
RESULTS = "etamp/*/pools/*/out"
SCENES = "etamp/*/jobs/*/scene"

# (role, flow, messages, key expression): ingress is what the role's sessions send the router, egress
# what the router delivers to them
_ALLOWED: tuple[tuple[str, str, tuple[str, ...], str], ...] = (
    (WORKER, "ingress", ("liveliness_token", "liveliness_query"), TOKENS),
    (WORKER, "ingress", ("declare_queryable", "reply"), HELLO),
    (WORKER, "ingress", ("declare_subscriber",), INBOX),
    (WORKER, "ingress", ("put",), RESULTS),
    (WORKER, "ingress", ("query",), SCENES),
    (WORKER, "egress", ("liveliness_token",), TOKENS),
    (WORKER, "egress", ("query",), HELLO),
    (WORKER, "egress", ("put",), INBOX),
    (WORKER, "egress", ("reply", "declare_queryable"), SCENES),
    # a publisher sends only where it knows a subscriber: it must be told of the pools' inboxes
    (WORKER, "egress", ("declare_subscriber",), RESULTS),
    (COORDINATOR, "ingress", ("declare_liveliness_subscriber", "liveliness_query"), TOKENS),
    (COORDINATOR, "ingress", ("query",), HELLO),
    (COORDINATOR, "ingress", ("put",), INBOX),
    (COORDINATOR, "ingress", ("declare_subscriber",), RESULTS),
    (COORDINATOR, "ingress", ("declare_queryable", "reply"), SCENES),
    (COORDINATOR, "egress", ("liveliness_token",), TOKENS),
    (COORDINATOR, "egress", ("reply", "declare_queryable"), HELLO),
    (COORDINATOR, "egress", ("put",), RESULTS),
    (COORDINATOR, "egress", ("query",), SCENES),
    (COORDINATOR, "egress", ("declare_subscriber",), INBOX),
)


def role_of(user: str) -> str:
    return WORKER if _WORKER_NAME.fullmatch(user) else COORDINATOR


def users_of(users_file: Path) -> list[str]:
    """The user names of a Zenoh ``user:password`` dictionary file."""
    names = []
    for line in Path(users_file).read_text().splitlines():
        name, colon, _ = line.strip().partition(":")
        if colon and name:
            names.append(name)
    return names


def access_control(users: Iterable[str]) -> dict[str, Any]:
    """Zenoh's ``access_control`` section binding each user to its role; everything else denied."""
    by_role: dict[str, list[str]] = {WORKER: [], COORDINATOR: []}
    for user in dict.fromkeys(users):
        by_role[role_of(user)].append(user)
    rules: list[dict[str, Any]] = []
    by_subject: dict[str, list[str]] = {role: [] for role in by_role}
    for i, (role, flow, messages, key) in enumerate(_ALLOWED):
        rule_id = f"{role}-{i}"
        rules.append(
            {
                "id": rule_id,
                "flows": [flow],
                "messages": list(messages),
                "key_exprs": [key],
                "permission": "allow",
            }
        )
        by_subject[role].append(rule_id)
    subjects = [{"id": role, "usernames": names} for role, names in by_role.items() if names]
    policies = [{"subjects": [s["id"]], "rules": by_subject[str(s["id"])]} for s in subjects]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
