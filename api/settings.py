"""The service's configuration: one ``Settings`` object, read from ``ETAMP_*`` environment variables and
overridden by ``etamp serve`` flags. Everything the API, the queue and the store need is here, so tests
build a service from one value.
"""

from __future__ import annotations

import ipaddress
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, SecretStr, ValidationError, field_validator

if TYPE_CHECKING:
    from services.jobs.store import DbUrl

ENV_PREFIX = "ETAMP_"
MIB = 1024 * 1024


class SettingsError(ValueError):
    """A configuration value a person must fix; the message names the variable or flag."""


class Settings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    host: str = Field("127.0.0.1", description="address to bind; loopback unless told otherwise")
    port: int = Field(8000, ge=0, le=65535, description="TCP port (0: any free port)")
    data_dir: Path = Field(Path("data"), description="holds jobs.sqlite3 and recordings/<job>.rrd")
    workers: int | None = Field(
        None, ge=0, le=1024, description="local worker processes (default: CPU count)"
    )
    connect: str | None = Field(None, description="Zenoh endpoint of remote workers, e.g. tcp/10.0.0.5:7447")
    deployment: str = Field("default", pattern=r"^[A-Za-z0-9_-]{1,64}$", description="Zenoh key namespace")
    max_running: int = Field(
        1, ge=1, le=64, description="jobs running at once per coordinator; the rest wait in order"
    )
    db: str | None = Field(
        None,
        description="the job store: postgresql://USER@HOST/DB (shared by API replicas and coordinators) or "
        "sqlite:///PATH (default: DATA_DIR/jobs.sqlite3, owned by this one service)",
    )
    db_password: SecretStr | None = Field(
        None, description="password of the database user (ETAMP_DB_PASSWORD)"
    )
    db_password_file: Path | None = Field(
        None, description="file holding the database password (--db-password-file)"
    )
    coordinators: int = Field(
        1,
        ge=0,
        le=1,
        description="coordinators inside this process: 1 (runs jobs) or 0 (HTTP only; `etamp coordinator` "
        "processes on a shared PostgreSQL store run the jobs)",
    )
    recordings_dir: Path | None = Field(
        None,
        description="where recordings are written and served (default DATA_DIR/recordings); with several "
        "processes, one directory they all share",
    )
    lease_s: float = Field(
        10.0,
        ge=0.2,
        le=3600,
        description="a coordinator's lease on a running job; it renews it every third of it",
    )
    max_attempts: int = Field(
        3,
        ge=1,
        le=100,
        description="starts of a job before a lost coordinator fails it instead of re-queueing it",
    )
    coordinator_id: str | None = Field(
        None,
        pattern=r"^[A-Za-z0-9_.:-]{1,128}$",
        description="this coordinator's name (default HOST-PID-random)",
    )
    poll_interval_s: float = Field(
        1.0,
        gt=0,
        le=60,
        description="how often an idle coordinator looks for jobs besides the new-job signal",
    )
    on_restart: Literal["requeue", "interrupt"] = Field(
        "requeue", description="what happens at start-up to jobs that were running when the service stopped"
    )
    record: bool = Field(True, description="write recordings/<job>.rrd for each job")
    max_body_bytes: int = Field(1 * MIB, ge=1024, description="largest accepted request body")
    max_scene_bytes: int = Field(256 * 1024, ge=1024, description="largest custom scene (as JSON)")
    max_scene_bodies: int = Field(32, ge=1, description="most movable bodies in a custom scene")
    max_problem_objects: int = Field(
        5000, ge=1, description="most objects a domain package's problem may declare (counted before parsing)"
    )
    persist_interval_s: float = Field(1.0, gt=0, description="how often a running job's progress is saved")
    event_interval_s: float = Field(0.2, ge=0, description="least time between two progress events")
    shutdown_grace_s: float = Field(5.0, ge=0, description="how long stopping waits for running jobs")
    token: SecretStr | None = Field(
        None, description="bearer token of the API (ETAMP_TOKEN); when set, every write needs it"
    )
    token_file: Path | None = Field(None, description="file holding the bearer token (--token-file)")
    allowed_hosts: tuple[str, ...] = Field(
        (), description="Host header values served (default: loopback names, plus this machine's for 0.0.0.0)"
    )
    progress_interval_s: float = Field(
        0.5, gt=0, description="least time between two stored progress samples (a job's progress history)"
    )
    max_progress_samples: int = Field(
        2000,
        ge=10,
        description="most stored progress samples per run of a job (longer budgets sample sparser)",
    )
    packages: tuple[str, ...] = Field(
        (),
        description="domain packages jobs may name (ETAMP_PACKAGES, comma-separated; those registered "
        "under the etamp.domains entry points are allowed too); local workers serve them",
    )
    runner_factory: str = Field(
        "services.coordinator.pipeline_runner:make_runner",
        pattern=r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$",
        description="module:function that builds the job runner",
    )

    @field_validator("allowed_hosts", "packages", mode="before")
    @classmethod
    def _split_hosts(cls, v: Any) -> Any:
        if isinstance(v, str):  # ETAMP_ALLOWED_HOSTS=a,b / ETAMP_PACKAGES=a,b
            return tuple(h.strip() for h in v.split(",") if h.strip())
        return v

    @property
    def allowed_packages(self) -> list[str]:
        """The packages jobs may name: these and the ``etamp.domains`` entry points."""
        from domains.package import allow_list

        return allow_list(self.packages)

    @field_validator("allowed_hosts")
    @classmethod
    def _no_empty_host(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if any(not h or " " in h or "/" in h for h in v):
            raise ValueError(f"host names must be non-empty without spaces or '/', got {list(v)}")
        return v

    @field_validator("db")
    @classmethod
    def _db_url(cls, v: str | None) -> str | None:
        if v is not None:
            from services.jobs.store import parse_db_url

            parse_db_url(v)  # ValueError names the accepted forms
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

    @property
    def db_url(self) -> DbUrl:
        """The store: ``--db``, else the SQLite file in the data directory."""
        from services.jobs.store import DbUrl, parse_db_url

        if self.db is None:
            return DbUrl("sqlite", f"sqlite:{self.data_dir / 'jobs.sqlite3'}", self.data_dir / "jobs.sqlite3")
        return parse_db_url(self.db)

    @property
    def shared_store(self) -> bool:
        return self.db_url.dialect == "postgresql"

    @property
    def db_path(self) -> Path:
        """The SQLite file (with a PostgreSQL store: where it would be)."""
        return self.db_url.path or self.data_dir / "jobs.sqlite3"

    @property
    def recordings_path(self) -> Path:
        return self.recordings_dir or self.data_dir / "recordings"

    @property
    def db_secret(self) -> str | None:
        return None if self.db_password is None else self.db_password.get_secret_value()

    @classmethod
    def load(cls, environ: Mapping[str, str] | None = None, **overrides: Any) -> Settings:
        """Settings from ``ETAMP_<FIELD>`` variables, then ``overrides`` (flags; ``None`` means not given)."""
        environ = os.environ if environ is None else environ
        values: dict[str, Any] = {}
        origin: dict[str, str] = {}
        for name in cls.model_fields:
            var = ENV_PREFIX + name.upper()
            if var in environ and environ[var] != "":
                values[name] = environ[var]
                origin[name] = var
        for name, value in overrides.items():
            if name not in cls.model_fields:
                raise SettingsError(f"unknown setting {name!r}")
            if value is not None:
                values[name] = value
                origin[name] = "--" + name.replace("_", "-")
        if values.get("db_password_file") is not None:
            if "db_password" in values and origin.get("db_password_file", "").startswith(ENV_PREFIX):
                raise SettingsError("both ETAMP_DB_PASSWORD and ETAMP_DB_PASSWORD_FILE are set: keep one")
            values["db_password"] = _read_secret(Path(values["db_password_file"]), origin["db_password_file"])
            origin["db_password"] = origin["db_password_file"]
        if values.get("token_file") is not None:
            if "token" in values and origin.get("token_file", "").startswith(ENV_PREFIX):
                raise SettingsError("both ETAMP_TOKEN and ETAMP_TOKEN_FILE are set: keep one")
            values["token"] = _read_secret(Path(values["token_file"]), origin["token_file"])
            origin["token"] = origin["token_file"]
        try:
            return cls.model_validate(values)
        except ValidationError as exc:
            problems = []
            for err in exc.errors():
                field = str(err["loc"][0]) if err["loc"] else "?"
                shown = "***" if field in ("token", "db_password") else repr(values.get(field))
                if field == "db" and isinstance(values.get(field), str):
                    from services.jobs.store import redact

                    shown = repr(redact(values[field]))
                problems.append(f"{origin.get(field, field)}={shown}: {err['msg']}")
            raise SettingsError("invalid configuration: " + "; ".join(problems)) from None


MIN_TOKEN_CHARS = 16


def check_token(token: str) -> str:
    if len(token) < MIN_TOKEN_CHARS or token.strip() != token or any(c.isspace() for c in token):
        raise ValueError(
            f"the API token must be at least {MIN_TOKEN_CHARS} characters without spaces; make one with "
            "`python -c 'import secrets; print(secrets.token_urlsafe(32))'` (or `etamp certs`)"
        )
    return token


def _read_secret(path: Path, origin: str) -> str:
    try:
        text = path.read_text().strip()
    except OSError as exc:
        raise SettingsError(f"cannot read {origin} {path}: {exc.strerror or exc}") from None
    if not text:
        raise SettingsError(f"{origin} {path} is empty: put the secret in it (one line)")
    return text


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
