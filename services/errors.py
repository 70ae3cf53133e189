"""Errors a user can fix, shared by every command (kept apart from services.cli so that
``python -m services.cli`` and ``import services.cli`` raise and catch the same class)."""


class CliError(Exception):
    """An error a user can fix; printed as one line, exit code 2."""
