"""etamp's version, in one place: ``/health`` and the API's OpenAPI document report it, and the job store
records it beside each schema version it applies (``etamp db migrate``)."""

from __future__ import annotations


def version() -> str:
    try:
        from importlib.metadata import version as dist_version

        return dist_version("etamp")
    except Exception:  # not pip-installed: run from the source tree
        return "0.1.0"
