"""The job service's configuration: ``JobSettings``, read from ``ETAMP_*`` environment variables and
overridden by flags. It is what the store, the queue and a coordinator need (``etamp coordinator``,
``etamp db``); ``api.settings.Settings`` extends it with the HTTP side for ``etamp serve``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, SecretStr, ValidationError, field_validator

if TYPE_CHECKING:
    from services.jobs.store import DbUrl

ENV_PREFIX = "ETAMP_"


class SettingsError(ValueError):
    """A configuration value a person must fix; the message names the variable or flag."""


def split_commas(v: Any) -> Any:
    """``ETAMP_PACKAGES=a,b`` (a variable's one string) as a tuple; anything else as it is."""
    if isinstance(v, str):
        return tuple(h.strip() for h in v.split(",") if h.strip())
    return v


class JobSettings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    # a field read from a file (``--db-password-file``) -> the secret field it fills (``db_password``)
    SECRET_FILES: ClassVar[dict[str, str]] = {"db_password_file": "db_password"}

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
    persist_interval_s: float = Field(1.0, gt=0, description="how often a running job's progress is saved")
    event_interval_s: float = Field(0.2, ge=0, description="least time between two progress events")
    shutdown_grace_s: float = Field(5.0, ge=0, description="how long stopping waits for running jobs")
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

    @field_validator("packages", mode="before")
    @classmethod
    def _split_packages(cls, v: Any) -> Any:
        return split_commas(v)

    @property
    def allowed_packages(self) -> list[str]:
        """The packages jobs may name: these and the ``etamp.domains`` entry points."""
        from domains.package import allow_list

        return allow_list(self.packages)

    @field_validator("db")
    @classmethod
    def _db_url(cls, v: str | None) -> str | None:
        if v is not None:
            from services.jobs.store import parse_db_url

            parse_db_url(v)  # ValueError names the accepted forms
        return v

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
    def load(cls, environ: Mapping[str, str] | None = None, **overrides: Any) -> Self:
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
        for file_field, secret in cls.SECRET_FILES.items():
            if values.get(file_field) is not None:
                if secret in values and origin.get(file_field, "").startswith(ENV_PREFIX):
                    raise SettingsError(
                        f"both {ENV_PREFIX}{secret.upper()} and {ENV_PREFIX}{file_field.upper()} are set: "
                        "keep one"
                    )
                values[secret] = _read_secret(Path(values[file_field]), origin[file_field])
                origin[secret] = origin[file_field]
        try:
            return cls.model_validate(values)
        except ValidationError as exc:
            problems = []
            for err in exc.errors():
                field = str(err["loc"][0]) if err["loc"] else "?"
                shown = "***" if field in cls.SECRET_FILES.values() else repr(values.get(field))
                if field == "db" and isinstance(values.get(field), str):
                    from services.jobs.store import redact

                    shown = repr(redact(values[field]))
                problems.append(f"{origin.get(field, field)}={shown}: {err['msg']}")
            raise SettingsError("invalid configuration: " + "; ".join(problems)) from None


def _read_secret(path: Path, origin: str) -> str:
    try:
        text = path.read_text().strip()
    except OSError as exc:
        raise SettingsError(f"cannot read {origin} {path}: {exc.strerror or exc}") from None
    if not text:
        raise SettingsError(f"{origin} {path} is empty: put the secret in it (one line)")
    return text
