"""The service's configuration: one ``Settings`` object, read from ``ETAMP_*`` environment variables and
overridden by ``etamp serve`` flags. Everything the API, the queue and the store need is here, so tests
build a service from one value: the job service's own part (``services.jobs.settings.JobSettings``: the
store, the queue, the coordinator) and, here, the HTTP side (address, token, hosts, request limits).
"""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Any, ClassVar

from pydantic import Field, SecretStr, field_validator

from services.jobs.settings import JobSettings, SettingsError, split_commas

__all__ = ["MIB", "Settings", "SettingsError", "check_token", "is_loopback"]

MIB = 1024 * 1024


class Settings(JobSettings):
    SECRET_FILES: ClassVar[dict[str, str]] = {**JobSettings.SECRET_FILES, "token_file": "token"}

    host: str = Field("127.0.0.1", description="address to bind; loopback unless told otherwise")
    port: int = Field(8000, ge=0, le=65535, description="TCP port (0: any free port)")
    coordinators: int = Field(
        1,
        ge=0,
        le=1,
        description="coordinators inside this process: 1 (runs jobs) or 0 (HTTP only; `etamp coordinator` "
        "processes on a shared PostgreSQL store run the jobs)",
    )
    max_body_bytes: int = Field(1 * MIB, ge=1024, description="largest accepted request body")
    max_scene_bytes: int = Field(256 * 1024, ge=1024, description="largest custom scene (as JSON)")
    max_scene_bodies: int = Field(32, ge=1, description="most movable bodies in a custom scene")
    max_problem_objects: int = Field(
        5000, ge=1, description="most objects a domain package's problem may declare (counted before parsing)"
    )
    token: SecretStr | None = Field(
        None, description="bearer token of the API (ETAMP_TOKEN); when set, every write needs it"
    )
    token_file: Path | None = Field(None, description="file holding the bearer token (--token-file)")
    allowed_hosts: tuple[str, ...] = Field(
        (), description="Host header values served (default: loopback names, plus this machine's for 0.0.0.0)"
    )

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _split_hosts(cls, v: Any) -> Any:
        return split_commas(v)  # ETAMP_ALLOWED_HOSTS=a,b

    @field_validator("allowed_hosts")
    @classmethod
    def _no_empty_host(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if any(not h or " " in h or "/" in h for h in v):
            raise ValueError(f"host names must be non-empty without spaces or '/', got {list(v)}")
        return v

    @field_validator("token")
    @classmethod
    def _token_strength(cls, v: SecretStr | None) -> SecretStr | None:
        if v is not None:
            check_token(v.get_secret_value())
        return v

    @property
    def api_token(self) -> str | None:
        return None if self.token is None else self.token.get_secret_value()

    @property
    def loopback_only(self) -> bool:
        """Whether the service is reachable from this machine only (then reads need no token)."""
        return is_loopback(self.host)


MIN_TOKEN_CHARS = 16


def check_token(token: str) -> str:
    if len(token) < MIN_TOKEN_CHARS or token.strip() != token or any(c.isspace() for c in token):
        raise ValueError(
            f"the API token must be at least {MIN_TOKEN_CHARS} characters without spaces; make one with "
            "`python -c 'import secrets; print(secrets.token_urlsafe(32))'` (or `etamp certs`)"
        )
    return token


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
