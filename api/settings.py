"""The service's configuration: one ``Settings`` object, read from ``ETAMP_*`` environment variables and
overridden by ``etamp serve`` flags. Everything the API, the queue and the store need is here, so tests
build a service from one value.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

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
    max_running: int = Field(1, ge=1, le=64, description="jobs running at once; the rest wait in order")
    on_restart: Literal["requeue", "interrupt"] = Field(
        "requeue", description="what happens at start-up to jobs that were running when the service stopped"
    )
    record: bool = Field(True, description="write recordings/<job>.rrd for each job")
    max_body_bytes: int = Field(1 * MIB, ge=1024, description="largest accepted request body")
    max_scene_bytes: int = Field(256 * 1024, ge=1024, description="largest custom scene (as JSON)")
    max_scene_bodies: int = Field(32, ge=1, description="most movable bodies in a custom scene")
    persist_interval_s: float = Field(1.0, gt=0, description="how often a running job's progress is saved")
    event_interval_s: float = Field(0.2, ge=0, description="least time between two progress events")
    shutdown_grace_s: float = Field(10.0, ge=0, description="how long stopping waits for running jobs")
    progress_interval_s: float = Field(
        0.5, gt=0, description="least time between two stored progress samples (a job's progress history)"
    )
    max_progress_samples: int = Field(
        2000, ge=10, description="most stored progress samples per run of a job (longer budgets sample sparser)"
    )
    runner_factory: str = Field(
        "services.coordinator.runner:make_runner",
        pattern=r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$",
        description="module:function that builds the job runner",
    )

    @property
    def db_path(self) -> Path:
        return self.data_dir / "jobs.sqlite3"

    @property
    def recordings_dir(self) -> Path:
        return self.data_dir / "recordings"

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
        try:
            return cls.model_validate(values)
        except ValidationError as exc:
            problems = []
            for err in exc.errors():
                field = str(err["loc"][0]) if err["loc"] else "?"
                problems.append(f"{origin.get(field, field)}={values.get(field)!r}: {err['msg']}")
            raise SettingsError("invalid configuration: " + "; ".join(problems)) from None
