"""Errors a user can fix, shared by every command (kept apart from services.cli so that
``python -m services.cli`` and ``import services.cli`` raise and catch the same class)."""


class CliError(Exception):
    """An error a user can fix; printed as one line, exit code 2 (or ``code``, where a command documents a
    distinct one)."""

    def __init__(self, message: str, *, code: int = 2) -> None:
        super().__init__(message)
        self.code = code
