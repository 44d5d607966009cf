"""Service settings (pydantic-settings): every value from the environment with the prefix ``TRACKKEEPER_``.

=================================  ==============================  ==================================
environment variable               field                           default
=================================  ==============================  ==================================
``TRACKKEEPER_DATA_DIR``           ``data_dir``                    ``./trackkeeper-data``
``TRACKKEEPER_HOST``               ``host``                        ``127.0.0.1`` (loopback only)
``TRACKKEEPER_PORT``               ``port``                        ``8000``
``TRACKKEEPER_TOKEN``              ``token``                       unset: writes need no token
``TRACKKEEPER_BODY_LIMIT_BYTES``   ``body_limit_bytes``            1 MiB
``TRACKKEEPER_MAX_HORIZON_DAYS``   ``max_horizon_days``            1830 days (5 years)
``TRACKKEEPER_MAX_BUDGET_YEARS``   ``max_budget_years``            15 years
``TRACKKEEPER_MAX_MONTE_CARLO_SAMPLES`` ``max_monte_carlo_samples`` 2000
``TRACKKEEPER_WORKERS``            ``workers``                     2 worker processes
``TRACKKEEPER_PLAN_TIMEOUT_S``     ``plan_timeout_s``              600 s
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
    token: SecretStr | None = Field(default=None, description="bearer token required on every write if set")
    body_limit_bytes: int = Field(default=1_048_576, ge=1024, le=64 * 1_048_576)
    max_horizon_days: float = Field(default=1830.0, gt=0.0, le=ABSOLUTE_MAX_HORIZON_DAYS, allow_inf_nan=False)
    max_budget_years: int = Field(default=15, ge=1, le=30)
    max_monte_carlo_samples: int = Field(default=2000, ge=1, le=1_000_000)
    workers: int = Field(default=2, ge=1, le=64, description="worker processes (spawn) for plans and jobs")
    plan_timeout_s: float = Field(default=600.0, gt=0.0, le=86400.0, allow_inf_nan=False)
    plugins: tuple[str, ...] = Field(
        default=(), description="modules whose register(registry) adds strategies, job kinds or a verifier"
    )

    @field_validator("token", mode="before")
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

    def limits(self) -> dict[str, float | int]:
        return {
            "body_limit_bytes": self.body_limit_bytes,
            "max_horizon_days": self.max_horizon_days,
            "max_budget_years": self.max_budget_years,
            "max_monte_carlo_samples": self.max_monte_carlo_samples,
            "workers": self.workers,
            "plan_timeout_s": self.plan_timeout_s,
        }
