"""Service settings (pydantic-settings): every value from the environment with the prefix ``TRACKKEEPER_``.

=================================  ==============================  ==================================
environment variable               field                           default
=================================  ==============================  ==================================
``TRACKKEEPER_DATA_DIR``           ``data_dir``                    ``./trackkeeper-data``
``TRACKKEEPER_HOST``               ``host``                        ``127.0.0.1`` (loopback only)
``TRACKKEEPER_PORT``               ``port``                        ``8000``
``TRACKKEEPER_TOKEN``              ``token``                       unset: no token needed; set: every
                                                                  write *and read* needs it
``TRACKKEEPER_READ_TOKEN``         ``read_token``                  unset; a token good for reads only
``TRACKKEEPER_BODY_LIMIT_BYTES``   ``body_limit_bytes``            1 MiB
``TRACKKEEPER_MAX_HORIZON_DAYS``   ``max_horizon_days``            1830 days (5 years)
``TRACKKEEPER_MAX_BUDGET_YEARS``   ``max_budget_years``            15 years
``TRACKKEEPER_MAX_MONTE_CARLO_SAMPLES`` ``max_monte_carlo_samples`` 2000
``TRACKKEEPER_WORKERS``            ``workers``                     2 worker processes (embedded cluster)
``TRACKKEEPER_SCHEDULER``          ``scheduler``                   unset: an embedded Dask LocalCluster;
                                                                  ``tcp://HOST:PORT``: that cluster
``TRACKKEEPER_TASK_RETRIES``       ``task_retries``                2 (a task survives 2 dead workers)
``TRACKKEEPER_JOB_SLOTS``          ``job_slots``                   unset: worker threads - 1 (min 1)
``TRACKKEEPER_ADMISSION_PROCESSES`` ``admission_processes``      1 process for the admission checks
``TRACKKEEPER_MAX_QUEUED_JOBS``    ``max_queued_jobs``             32 per kind (plans in flight too)
``TRACKKEEPER_RETRY_AFTER_S``      ``retry_after_s``               30 s (``Retry-After`` of 429/503)
``TRACKKEEPER_PLAN_TIMEOUT_S``     ``plan_timeout_s``              600 s (the computation is stopped)
``TRACKKEEPER_SHUTDOWN_GRACE_S``   ``shutdown_grace_s``            10 s, then work is handed back
``TRACKKEEPER_HEADER_TIMEOUT_S``   ``header_timeout_s``            10 s to send the request head
``TRACKKEEPER_BODY_TIMEOUT_S``     ``body_timeout_s``              30 s to send the body (then 408)
``TRACKKEEPER_KEEP_ALIVE_S``       ``keep_alive_s``                5 s idle keep-alive
``TRACKKEEPER_PLUGINS``            ``plugins``                     none (JSON list of module names)
=================================  ==============================  ==================================

The limits are enforced by the service (422 naming the field and the limit, 413 for the body) and
reported by ``GET /healthz``. Nothing in a request is ever used as a file path: only ``data_dir`` is.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from analytics.schema import ABSOLUTE_MAX_HORIZON_DAYS  # noqa: F401 - the schema bound


class Settings(BaseSettings):
    """Configuration of one trackkeeper service instance (one data directory, one writer)."""

    model_config = SettingsConfigDict(env_prefix="TRACKKEEPER_", extra="forbid", frozen=True)

    data_dir: Path = Field(default=Path("trackkeeper-data"), description="directory of the SQLite database")
    host: str = Field(default="127.0.0.1", description="bind address; loopback unless told otherwise")
    port: int = Field(default=8000, ge=1, le=65535)
    token: SecretStr | None = Field(default=None, description="bearer token required on every request if set")
    read_token: SecretStr | None = Field(default=None, description="bearer token accepted on reads only")
    body_limit_bytes: int = Field(default=1_048_576, ge=1024, le=64 * 1_048_576)
    max_horizon_days: float = Field(default=1830.0, gt=0.0, le=ABSOLUTE_MAX_HORIZON_DAYS, allow_inf_nan=False)
    max_budget_years: int = Field(default=15, ge=1, le=30)
    max_monte_carlo_samples: int = Field(default=2000, ge=1, le=1_000_000)
    workers: int = Field(default=2, ge=1, le=64, description="worker processes (spawn) for plans and jobs")
    scheduler: str | None = Field(default=None, pattern=r"^(tcp|tls)://[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$",
                                  description="address of an existing Dask scheduler; unset: embedded cluster")
    task_retries: int = Field(default=2, ge=0, le=10, description="dead workers a task may survive")
    job_slots: int | None = Field(default=None, ge=1, le=1024, description="jobs running at once")
    admission_processes: int = Field(default=1, ge=1, le=64,
                                     description="processes running the admission checks (case, profile)")
    max_queued_jobs: int = Field(default=32, ge=1, le=100_000, description="queued + running jobs per kind")
    retry_after_s: float = Field(default=30.0, gt=0.0, le=3600.0, allow_inf_nan=False)
    plan_timeout_s: float = Field(default=600.0, gt=0.0, le=86400.0, allow_inf_nan=False)
    shutdown_grace_s: float = Field(default=10.0, ge=0.0, le=3600.0, allow_inf_nan=False)
    header_timeout_s: float = Field(default=10.0, gt=0.0, le=600.0, allow_inf_nan=False)
    body_timeout_s: float = Field(default=30.0, gt=0.0, le=3600.0, allow_inf_nan=False)
    keep_alive_s: int = Field(default=5, ge=1, le=600)
    plugins: tuple[str, ...] = Field(
        default=(), description="modules whose register(registry) adds strategies, job kinds or a verifier"
    )

    @field_validator("token", "read_token", "scheduler", mode="before")
    @classmethod
    def _empty_token_is_none(cls, v: object) -> object:
        if isinstance(v, str) and v.strip() == "":
            return None
        return v

    @property
    def database_path(self) -> Path:
        return self.data_dir / "trackkeeper.sqlite3"

    def token_value(self) -> str | None:
        return None if self.token is None else self.token.get_secret_value()

    def read_token_value(self) -> str | None:
        return None if self.read_token is None else self.read_token.get_secret_value()

    def limits(self) -> dict[str, float | int]:
        return {
            "body_limit_bytes": self.body_limit_bytes,
            "max_horizon_days": self.max_horizon_days,
            "max_budget_years": self.max_budget_years,
            "max_monte_carlo_samples": self.max_monte_carlo_samples,
            "workers": self.workers,
            "plan_timeout_s": self.plan_timeout_s,
            "max_queued_jobs": self.max_queued_jobs,
            "task_retries": self.task_retries,
            "shutdown_grace_s": self.shutdown_grace_s,
        }
