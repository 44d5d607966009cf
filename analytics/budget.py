"""Mission-life fuel budgets: Monte Carlo over what is uncertain (solar activity, drag, execution,
navigation) of the fast budget model (analytics/fast_model.py: the D'' basis, the analytic controller
``FastControl`` and the simulator ``simulate_fast``), distributed on Dask.

This module holds the request (``BudgetSpec``; ``control_for`` and ``build_basis`` map it onto the fast
model), the uncertainty model (``ForecastErrorModel``, ``StormModel``, the per-sample errors), the Monte
Carlo tasks and orchestration (``run_budget``), and the results (``BudgetResult``, the fan chart and the
HTML report).

Monte Carlo
-----------
Sample ``i`` draws from ``numpy.random.SeedSequence(seed).spawn(samples)[i]`` only (never from worker
state), so results are identical whatever the number of workers or the chunking.

* Solar forecast error, sized from the CelesTrak observed record (``forecast_error_model``): a
  multiplicative error exp(eps) on F10.7 and F10.7a of every forecast day (CelesTrak PREDICTED days;
  every day of a preset or user profile, which are forecasts issued at the start), eps = level +
  month. *Level*: the error of a smoothed-cycle forecast at lead L, from a hindcast over the record
  (1957 ->): at each month the latest 13-month smoothed F10.7 is projected along the mean cycle shape
  (the average of the observed cycles aligned on their minima); rms ln error at lead L + 6 months
  (the smoothed value is 6 months old when issued) = 0.06 at 0 months, ~0.14 at 1 year, ~0.28 after
  4-5 years. Sampled as a random walk whose variance follows that curve. *Month*: the scatter of
  monthly means about the smoothed cycle, AR(1) at monthly steps (sigma ~ 0.086, lag-1
  correlation ~ 0.38), which a smoothed prediction cannot forecast. The density response
  is interpolated (cubic spline in ln(scale), per time) between NRLMSIS tables of uniformly
  perturbed profiles 0.25 apart in ln(scale) (``analytics.fast_model.perturbed_f107``: F s, bending smoothly onto a
  ~60 sfu floor and a 390 sfu cap, exact for s = 1).
* Geomagnetic storms: on forecast days a day is a storm day (daily Ap >= 30, NOAA's old "minor storm"
  and above) with the CelesTrak record's frequency (``storm_rate_per_year`` overrides it), its Ap drawn
  from the record's storm days; ln(density) is taken linear in Ap through the nominal table and one
  NRLMSIS table at Ap = 100 (``STORM_TABLE_AP``). Quiet days keep the forecast's Ap (monthly
  predictions carry ap = 15, a climatological mean: the storms come on top, a conservative choice).
* Drag area x C_D: one factor per sample, 1-sigma ``drag_sigma_pct`` (default 10 %, normal truncated at
  3 sigma) on the truth's decay; the controllers' forecast does not know it. Isp: one factor per sample,
  1-sigma ``isp_sigma_pct`` (default 3 %), in the rocket equation.
* Execution: the magnitude of every burn, 1-sigma ``magnitude_error_pct`` (default 2 %; CBERS figures
  are not published), and its thrust direction, 1-sigma ``pointing_sigma_deg`` per axis (default 1 deg):
  the along-track part is cos(theta) of the burn (the propellant is the whole burn's).
* Navigation: the smoothed D and D-dot the controller triggers and sizes a burn with carry errors
  of 1-sigma ``nav_sigma_d_m`` and ``nav_sigma_ddot_m_per_day``. Default: the rms residuals of the
  closed-loop controller's estimates (GPS + Kalman navigator) after removing the lag, measured on
  the moderate profile (60 d at +-3.9 km, 30 d at +-100 m, seed 1): 9 m and 27 m/day with the
  3 h / 6 h windows, 8 m and 19 m/day with 8 h / 20 h (``NAV_SIGMAS``).

Size (~910 lines, ~50 of them this docstring): one pipeline from the request to the result. ``BudgetSpec``
validates every field (~140 lines), the forecast-error and storm models are sized from the CelesTrak record here,
and the Monte Carlo runs them in this process or on Dask in the same order (``run_budget``); the fast model itself
is analytics/fast_model.py. If it grows, the seam is the uncertainty model ("solar forecast error" and the storm
model) into a module of its own.
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, date, datetime, timedelta
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

from analytics.fast_model import (
    BASIS_STEP_S,
    DT_C_S,
    FAST_MODEL_ERROR,
    LOCKOUT_S,
    MPC_HORIZON_S,
    MPC_HYSTERESIS_FRACTION,
    MPC_LATENCY_S,
    STORM_TABLE_AP,
    STRATEGY_LAWS,
    DriftBasis,
    FastControl,
    FastRun,
    assemble_basis,
    drag_task,
    geometry_task,
    simulate_fast,
    storm_ln_factor,
)
from models import spaceweather
from models.constants import SECONDS_PER_DAY
from models.drift import drift_rate_change_per_delta_a
from models.errors import InputError
from models.reference import ReferenceOrbit, reference_preset
from models.satellite import DEFAULT_PRESET, Satellite
from models.satellite import preset as satellite_preset
from models.spaceweather import SolarProfile, ValueFlag
from models.versions import package_versions
from planner.galski import window_samples

__all__ = [
    "MAX_SAMPLES",
    "MAX_YEARS",
    "STRATEGIES",
    "BudgetResult",
    "BudgetSpec",
    "ForecastErrorModel",
    "build_basis",
    "budget_report_html",
    "fan_chart",
    "fan_chart_png",
    "forecast_error_model",
    "run_budget",
]

FloatArray = npt.NDArray[np.float64]
ProgressHook = Callable[[int, int], None]  # (done, total) tasks

STRATEGIES = ("galski", "kuga", "constant", "nlp", "nlp-mpc")
PROFILES = ("celestrak", *spaceweather.PRESET_NAMES)
MAX_SAMPLES = 10_000  # Monte Carlo samples per request (documented limit)
MAX_YEARS = 15.0  # years; CelesTrak monthly predictions end in 2041
JULIAN_YEAR_S = 365.25 * SECONDS_PER_DAY  # s, budget years are Julian years from the start
MONTH_S = JULIAN_YEAR_S / 12.0  # s, fan-chart and forecast-error step
LN_SCALE_SPACING = 0.25  # spacing of the NRLMSIS tables in ln(F10.7 scale)
LN_SCALE_HALF_SIGMAS = 4.0  # the tables span +-4 sigma of the largest forecast error of the horizon
SMOOTHING_DELAY_MONTHS = 6  # a centred 13-month smoothed value is 6 months old when it is known
# closed-loop residuals of the controller's smoothed estimates after removing the lag (moderate, galski,
# 60 days at +-3.9 km and 30 days at +-100 m, seed 1; see the module docstring)
NAV_SIGMAS = {  # D-dot window <= 12 h / longer: (sigma of smoothed D in m, of smoothed D-dot in m/day)
    "short": (9.0, 27.0),
    "long": (8.0, 19.0),
}
MAGNITUDE_ERROR_PCT = 2.0  # %, 1-sigma burn magnitude error (assumed; not published for CBERS)
DRAG_SIGMA_PCT = 10.0  # %, 1-sigma of drag area x C_D per sample (a stated spread; CBERS attitude/C_D not published)
ISP_SIGMA_PCT = 3.0  # %, 1-sigma of the specific impulse per sample (hydrazine thruster spread, assumed)
POINTING_SIGMA_DEG = 1.0  # deg, 1-sigma per axis of a burn's thrust direction (assumed)
STORM_AP = 30.0  # daily Ap of a storm day (NOAA's old scale: 30-49 minor, 50-99 major, >= 100 severe storm)
# nlp / nlp-mpc estimate D and D-dot from a 2-day least-squares fit at the current time (no smoothing lag);
# its residual sigmas are assumed (not measured here: chosen so that navigation alone adds the ~2 burns a year
# at +-100 m the closed loop's nlp-mpc makes over the fast model's nominal run, 65 vs 63): 1 m and 1 m/day
NLP_NAV_SIGMAS = (1.0, 1.0)
PERCENTILES = (50.0, 90.0, 99.0)
FAN_PERCENTILES = (1.0, 10.0, 50.0, 90.0, 99.0)


# --------------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------------
def _real(name: str, value: object, lo: float, hi: float, unit: str = "", lo_open: bool = False) -> float:
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    if not (ok and math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi):
        rng = f"({lo:g}, {hi:g}]" if lo_open else f"[{lo:g}, {hi:g}]"
        raise InputError(f"{name}: {value!r} is outside the allowed range {rng} {unit}".rstrip())
    return v


def _int(name: str, value: object, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not lo <= int(value) <= hi:
        raise InputError(f"{name}: {value!r} is outside the allowed range {lo}..{hi} (an integer)")
    return int(value)


def _utc_midnight(name: str, value: object) -> datetime:
    if isinstance(value, str):
        try:
            value = datetime.fromisoformat(value.replace("Z", "+00:00"))
        except ValueError as exc:
            raise InputError(f"{name}: {value!r} is not an ISO date YYYY-MM-DD") from exc
    if isinstance(value, datetime):
        if value.tzinfo is None:
            value = value.replace(tzinfo=UTC)
        v = value.astimezone(UTC)
        if (v.hour, v.minute, v.second, v.microsecond) != (0, 0, 0, 0):
            raise InputError(f"{name}: {value.isoformat()} must be a UTC midnight (a date)")
        return v
    if isinstance(value, date):
        return datetime(value.year, value.month, value.day, tzinfo=UTC)
    raise InputError(f"{name}: {value!r} is not a date (YYYY-MM-DD)")


# --------------------------------------------------------------------------------------------------
# the request
# --------------------------------------------------------------------------------------------------
def default_start() -> datetime:
    """The first forecast day of the CelesTrak file shipped with ``spaceweather`` (deterministic)."""
    return datetime.combine(_first_predicted_day(), datetime.min.time(), tzinfo=UTC)


@lru_cache(maxsize=1)
def _first_predicted_day() -> date:
    first, last = spaceweather.celestrak_coverage()
    prof = spaceweather.from_celestrak(first, (last - first).days + 1)
    forecast = ~np.isin(prof.f107_flag, (int(ValueFlag.OBSERVED), int(ValueFlag.INTERPOLATED)))
    return prof.date_of(int(np.argmax(forecast))) if forecast.any() else last + timedelta(days=1)


@dataclass(frozen=True)
class BudgetSpec:
    """A fuel-budget request. Validated on construction (InputError names field, value and range).

    ``satellite``: a ``models.satellite.Satellite`` or a preset name (default CBERS); ``reference``: any
    ``ReferenceOrbit`` (default the preset's, ``models.reference.reference_preset``).
    ``profile``: ``'celestrak'`` (CelesTrak observed record and monthly predictions from ``start``),
    a preset name (``moderate``, ``critical``, ``critical_360``, ``quiet``) or a user
    ``SolarProfile`` covering the horizon. ``start``: a date (default: the first forecast day of the
    shipped CelesTrak file; a preset starts there too; a user profile defaults to its own start).
    ``deadband_m``: control limits +-deadband_m; ``requirement_m`` the band for time outside (default
    the control limits); ``drift0_m`` D at the start. ``strategy``: one of ``STRATEGIES`` (``step_m`` for
    constant). ``samples`` Monte Carlo samples (1..MAX_SAMPLES); ``years`` in (0, MAX_YEARS].

    The uncertainty model (each a field with its default, all in the provenance): ``solar_uncertainty``
    (F10.7 forecast error by lead time, ``forecast_error_model``), ``geomagnetic_storms`` (storm days drawn
    at ``storm_rate_per_year``, None: the CelesTrak record's rate of days with Ap >= 30, their Ap drawn from
    the record's storm days), ``drag_sigma_pct`` (drag area x C_D, 1-sigma per sample), ``isp_sigma_pct``
    (per sample), ``magnitude_error_pct`` and ``pointing_sigma_deg`` (per burn), ``nav_sigma_d_m`` and
    ``nav_sigma_ddot_m_per_day`` (per decision; None: the strategy's defaults, see the module docstring).
    """

    years: float = 5.0
    samples: int = 200
    seed: int = 1
    start: date | datetime | str | None = None
    profile: str | SolarProfile = "celestrak"
    deadband_m: float = 3900.0
    requirement_m: float | None = None
    strategy: str = "galski"
    step_m: float = 3.0
    satellite: Satellite | str = DEFAULT_PRESET
    reference: ReferenceOrbit | None = None
    drift0_m: float = 0.0
    solar_uncertainty: bool = True
    geomagnetic_storms: bool = True
    storm_rate_per_year: float | None = None
    drag_sigma_pct: float = DRAG_SIGMA_PCT
    isp_sigma_pct: float = ISP_SIGMA_PCT
    magnitude_error_pct: float = MAGNITUDE_ERROR_PCT
    pointing_sigma_deg: float = POINTING_SIGMA_DEG
    nav_sigma_d_m: float | None = None  # None: NAV_SIGMAS for the smoothing windows (NLP_NAV_SIGMAS for nlp*)
    nav_sigma_ddot_m_per_day: float | None = None
    smoothing_lag: bool = True
    chunk_size: int = 50

    def __post_init__(self) -> None:
        _real("years", self.years, 0.0, MAX_YEARS, "years", lo_open=True)
        _int("samples", self.samples, 1, MAX_SAMPLES)
        _int("seed", self.seed, 0, 2**63 - 1)
        if self.strategy not in STRATEGIES:
            raise InputError(f"strategy: {self.strategy!r} is not one of {', '.join(STRATEGIES)}")
        _real("deadband_m", self.deadband_m, 1.0, 100e3, "m")
        if self.requirement_m is not None:
            _real("requirement_m", self.requirement_m, 1.0, 100e3, "m")
        _real("drift0_m", self.drift0_m, -float(self.deadband_m), float(self.deadband_m), "m")
        _real("step_m", self.step_m, 0.0, 1000.0, "m", lo_open=True)
        _real("magnitude_error_pct", self.magnitude_error_pct, 0.0, 50.0, "%")
        _real("drag_sigma_pct", self.drag_sigma_pct, 0.0, 30.0, "%")
        _real("isp_sigma_pct", self.isp_sigma_pct, 0.0, 30.0, "%")
        _real("pointing_sigma_deg", self.pointing_sigma_deg, 0.0, 30.0, "deg")
        if self.storm_rate_per_year is not None:
            _real("storm_rate_per_year", self.storm_rate_per_year, 0.0, 365.0, "days/year")
        if self.nav_sigma_d_m is not None:
            _real("nav_sigma_d_m", self.nav_sigma_d_m, 0.0, 1e4, "m")
        if self.nav_sigma_ddot_m_per_day is not None:
            _real("nav_sigma_ddot_m_per_day", self.nav_sigma_ddot_m_per_day, 0.0, 1e4, "m/day")
        _int("chunk_size", self.chunk_size, 1, 10_000)
        for name in ("solar_uncertainty", "smoothing_lag", "geomagnetic_storms"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"{name}: {getattr(self, name)!r} must be true or false")
        if isinstance(self.profile, SolarProfile):
            pass
        elif self.profile not in PROFILES:
            raise InputError(f"profile: {self.profile!r} is not one of {', '.join(PROFILES)} (or a SolarProfile)")
        if isinstance(self.satellite, str):
            object.__setattr__(self, "satellite", satellite_preset(self.satellite))  # InputError if unknown
        elif not isinstance(self.satellite, Satellite):
            raise InputError(f"satellite: {self.satellite!r} is not a Satellite or a preset name")
        if self.reference is None:
            object.__setattr__(self, "reference", reference_preset(DEFAULT_PRESET))
        elif not isinstance(self.reference, ReferenceOrbit):
            raise InputError(f"reference: {self.reference!r} is not a ReferenceOrbit")
        if self.start is not None:
            object.__setattr__(self, "start", _utc_midnight("start", self.start))

    @property
    def sat(self) -> Satellite:
        assert isinstance(self.satellite, Satellite)  # normalised in __post_init__
        return self.satellite

    @property
    def ref(self) -> ReferenceOrbit:
        assert self.reference is not None  # normalised in __post_init__
        return self.reference

    @property
    def horizon_s(self) -> float:
        return float(self.years) * JULIAN_YEAR_S

    @property
    def epoch(self) -> datetime:
        if isinstance(self.start, datetime):
            return self.start
        if isinstance(self.profile, SolarProfile):
            return self.profile.start
        return default_start()

    def uncertainty(self) -> dict[str, Any]:
        """The uncertainty model as stated (provenance)."""
        sig_d, sig_v = nav_sigmas(self)
        return {
            "solar_forecast_error": self.solar_uncertainty,
            "geomagnetic_storms": self.geomagnetic_storms,
            "storm_rate_per_year": self.storm_rate_per_year if self.storm_rate_per_year is not None
            else "CelesTrak record", "storm_threshold_ap": STORM_AP,
            "drag_area_cd_sigma_pct": self.drag_sigma_pct, "isp_sigma_pct": self.isp_sigma_pct,
            "magnitude_error_pct": self.magnitude_error_pct, "pointing_sigma_deg": self.pointing_sigma_deg,
            "navigation_sigma_d_m": sig_d, "navigation_sigma_d_dot_m_per_day": sig_v,
        }

    def to_dict(self) -> dict[str, Any]:
        prof = self.profile.name if isinstance(self.profile, SolarProfile) else self.profile
        sat = self.sat
        ref = self.ref
        return {"years": self.years, "samples": self.samples, "seed": self.seed, "start": self.epoch.date().isoformat(),
                "profile": prof, "deadband_m": self.deadband_m, "requirement_m": self.requirement_m or self.deadband_m,
                "drift0_m": self.drift0_m, "strategy": self.strategy,
                "step_m": self.step_m if self.strategy == "constant" else None,
                "satellite": {"name": sat.name, "mass_kg": sat.mass_kg, "drag_area_m2": sat.drag_area_m2, "cd": sat.cd,
                              "isp_s": sat.isp_s},
                "reference": {"a_m": float(ref.a_m), "inclination_deg": math.degrees(ref.i_rad), "ltdn_h": ref.ltdn_h,
                              "revs_per_day": ref.revs_per_day},
                "uncertainty": self.uncertainty(), "smoothing_lag": self.smoothing_lag}


def nav_sigmas(spec: BudgetSpec) -> tuple[float, float]:
    """(sigma of the controller's D in m, of its D-dot in m/day) for ``spec``'s strategy."""
    if spec.strategy in ("nlp", "nlp-mpc"):
        sig_d, sig_v = NLP_NAV_SIGMAS
    else:
        from analytics.scenario import Scenario

        period = 2 * math.pi / spec.ref.u_dot
        profile_name = spec.profile if isinstance(spec.profile, str) else "user"
        sc = Scenario(law=spec.strategy, profile=profile_name, deadband_m=spec.deadband_m, step_m=spec.step_m)
        _, win_dd = sc.windows_s(period, DT_C_S)
        sig_d, sig_v = NAV_SIGMAS["short" if win_dd <= 12 * 3600.0 else "long"]
    if spec.nav_sigma_d_m is not None:
        sig_d = spec.nav_sigma_d_m
    if spec.nav_sigma_ddot_m_per_day is not None:
        sig_v = spec.nav_sigma_ddot_m_per_day
    return sig_d, sig_v


def load_budget_profile(spec: BudgetSpec) -> SolarProfile:
    """The solar profile of a request, covering [start, start + years] plus 3 days (InputError if not)."""
    epoch = spec.epoch
    n_days = int(math.ceil(spec.horizon_s / SECONDS_PER_DAY)) + 3
    if isinstance(spec.profile, SolarProfile):
        prof = spec.profile
        t0 = (epoch - prof.start).total_seconds()
        try:
            prof.require_cover(t0, t0 + n_days * SECONDS_PER_DAY)
        except InputError as exc:
            raise InputError(f"profile: {exc}") from exc
        return prof
    if spec.profile == "celestrak":
        return spaceweather.from_celestrak(epoch.date(), n_days)
    return spaceweather.preset(spec.profile, start=epoch, days=n_days)


# --------------------------------------------------------------------------------------------------
# solar forecast error, sized from the CelesTrak observed record
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ForecastErrorModel:
    """ln-error of forecast F10.7 (see the module docstring).

    ``sigma_level[k]``: rms ln error of the smoothed level at lead k months (non-decreasing, held
    beyond the last lead); ``sigma_month``, ``phi_month``: AR(1) scatter of monthly means about the
    smoothed cycle."""

    sigma_level: FloatArray
    sigma_month: float
    phi_month: float
    record: str
    cycles: int

    def level_sigma(self, lead_months: FloatArray) -> FloatArray:
        k = np.arange(self.sigma_level.size, dtype=float)
        return np.asarray(np.interp(lead_months, k, self.sigma_level), dtype=np.float64)

    def max_sigma(self, horizon_s: float) -> float:
        lead = np.array([horizon_s / MONTH_S])
        return float(math.hypot(float(self.level_sigma(lead)[0]), self.sigma_month))

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": "hindcast of a mean-cycle-shape forecast anchored at the latest 13-month smoothed F10.7 "
                      f"(+{SMOOTHING_DELAY_MONTHS} months smoothing delay), over the CelesTrak observed record; "
                      "plus AR(1) monthly scatter about the smoothed cycle",
            "record": self.record, "cycles": self.cycles,
            "sigma_ln_level": {f"{m}_months": round(float(self.sigma_level[m]), 4) for m in (0, 12, 24, 36, 48, 60)
                               if m < self.sigma_level.size},
            "sigma_ln_month": round(self.sigma_month, 4), "phi_month": round(self.phi_month, 4),
        }


@lru_cache(maxsize=1)
def forecast_error_model(max_lead_months: int = 180) -> ForecastErrorModel:
    """Size the solar forecast error from the CelesTrak observed record (computed once per process)."""
    first, last = spaceweather.celestrak_coverage()
    prof = spaceweather.from_celestrak(first, (last - first).days + 1)
    obs = np.isin(prof.f107_flag, (int(ValueFlag.OBSERVED), int(ValueFlag.INTERPOLATED)))
    n_obs = int(np.argmin(obs)) if not obs.all() else obs.size
    f = prof.f107_sfu[:n_obs]
    d0 = prof.start.date()
    months = np.array([(d0 + timedelta(days=i)).year * 12 + (d0 + timedelta(days=i)).month - 1
                       for i in range(n_obs)])
    _, inv, counts = np.unique(months, return_inverse=True, return_counts=True)
    monthly = np.bincount(inv, f) / counts
    monthly = monthly[counts >= 20]  # drop a partial first/last month
    w = np.ones(13)
    w[0] = w[-1] = 0.5
    smooth = np.convolve(monthly, w / w.sum(), mode="valid")  # SIDC 13-month smoothing, months 6..n-7
    resid = np.log(monthly[6:-6] / smooth)
    sigma_m = float(np.std(resid))
    phi = float(np.corrcoef(resid[:-1], resid[1:])[0, 1])
    ln_s = np.log(smooth)
    n = ln_s.size
    minima = [i for i in range(n) if ln_s[i] == ln_s[max(0, i - 60):i + 61].min()]
    phase = np.full(n, -1)
    for j, i0 in enumerate(minima):
        i1 = minima[j + 1] if j + 1 < len(minima) else n
        phase[i0:i1] = np.arange(i1 - i0)
    span = max_lead_months + SMOOTHING_DELAY_MONTHS + 200
    mean_cycle = np.full(span, np.nan)
    for k in range(span):
        vals = [ln_s[i0 + k] for i0 in minima if i0 + k < n]
        if len(vals) >= 3:
            mean_cycle[k] = float(np.mean(vals))
    sig = np.full(max_lead_months + 1, np.nan)
    for lead in range(max_lead_months + 1):
        L = lead + SMOOTHING_DELAY_MONTHS
        i = np.arange(max(n - L, 0))
        ok = phase[i] >= 0
        i = i[ok]
        ph = phase[i]
        ok = (ph + L < span) & np.isfinite(mean_cycle[np.minimum(ph + L, span - 1)]) & np.isfinite(mean_cycle[ph])
        i, ph = i[ok], ph[ok]
        if i.size < 60:
            break
        err = ln_s[i + L] - (ln_s[i] + mean_cycle[ph + L] - mean_cycle[ph])
        sig[lead] = float(np.sqrt(np.mean(err * err)))
    good = np.isfinite(sig)
    last_good = int(np.flatnonzero(good)[-1])
    sig[~good] = sig[last_good]
    sig = np.maximum.accumulate(sig)
    record = (f"CelesTrak observed F10.7 {first.isoformat()}..{prof.date_of(n_obs - 1).isoformat()} "
              f"({monthly.size} months)")
    return ForecastErrorModel(sig, sigma_m, phi, record, max(len(minima) - 1, 0))


def _forecast_lead_days(profile: SolarProfile, epoch: datetime, n_days: int, source_flags: bool) -> FloatArray:
    """Lead time (days) of each day from ``epoch``: NaN where the value is observed (no error)."""
    d0 = int(round((epoch - profile.start).total_seconds() / SECONDS_PER_DAY))
    idx = d0 + np.arange(n_days)
    idx = np.minimum(idx, profile.n_days - 1)
    if not source_flags:
        return np.arange(n_days, dtype=float)
    flags = profile.f107_flag[idx]
    forecast = ~np.isin(flags, (int(ValueFlag.OBSERVED), int(ValueFlag.INTERPOLATED)))
    if not forecast.any():
        return np.full(n_days, np.nan)
    k0 = int(np.argmax(forecast))
    # the forecast was issued when the observed record ends (the first predicted day of the file)
    lead = np.arange(n_days, dtype=float) - k0
    lead[lead < 0] = np.nan
    return lead


def _solar_ln_scale(rng: np.random.Generator, model: ForecastErrorModel, lead_days: FloatArray) -> FloatArray:
    """One sample of eps per day (0 where observed): level random walk + AR(1) monthly scatter."""
    finite = np.isfinite(lead_days)
    n_nodes = int(math.ceil((np.nanmax(lead_days) if finite.any() else 0.0) * SECONDS_PER_DAY / MONTH_S)) + 2
    z_level = rng.standard_normal(n_nodes)
    z_month = rng.standard_normal(n_nodes)
    node_months = np.arange(n_nodes, dtype=float)
    var = model.level_sigma(node_months) ** 2
    inc = np.sqrt(np.diff(np.concatenate(([0.0], var))).clip(min=0.0))
    level = np.cumsum(inc * z_level)
    month = np.empty(n_nodes)
    month[0] = model.sigma_month * z_month[0]
    c = math.sqrt(max(1.0 - model.phi_month**2, 0.0)) * model.sigma_month
    for j in range(1, n_nodes):
        month[j] = model.phi_month * month[j - 1] + c * z_month[j]
    eps = np.zeros(lead_days.size)
    lead_m = lead_days[finite] * SECONDS_PER_DAY / MONTH_S
    eps[finite] = np.interp(lead_m, node_months, level + month)
    return eps


def _scale_grid(model: ForecastErrorModel | None, lead_days: FloatArray) -> FloatArray:
    """ln(scale) of the NRLMSIS tables: +-4 sigma of the largest forecast error met, 0.25 apart (just the
    nominal table when nothing is uncertain)."""
    if model is None or not np.isfinite(lead_days).any():
        return np.array([0.0])
    half = LN_SCALE_HALF_SIGMAS * model.max_sigma(float(np.nanmax(lead_days)) * SECONDS_PER_DAY)
    n_half = max(2, int(math.ceil(half / LN_SCALE_SPACING)))
    return np.linspace(-half, half, 2 * n_half + 1)



def _ap_daily(profile: SolarProfile, spec: BudgetSpec) -> FloatArray:
    """The profile's daily-mean Ap for each day from the budget's epoch (the last day held beyond the profile)."""
    d0 = int(round((spec.epoch - profile.start).total_seconds() / SECONDS_PER_DAY))
    n_days = int(math.ceil(spec.horizon_s / SECONDS_PER_DAY)) + 3
    idx = np.minimum(d0 + np.arange(n_days), profile.n_days - 1)
    return np.asarray(profile.ap_daily_mean[idx], dtype=np.float64)


@dataclass(frozen=True)
class StormModel:
    """Geomagnetic storm days: a day is a storm day with probability ``rate_per_year / 365.25``, its daily Ap
    drawn from ``ap_values`` (the record's storm days)."""

    rate_per_year: float
    ap_values: FloatArray
    record: str

    def to_dict(self) -> dict[str, Any]:
        q = np.percentile(self.ap_values, (50, 90, 99)) if self.ap_values.size else [math.nan] * 3
        return {"method": f"storm days (daily Ap >= {STORM_AP:g}) drawn independently per forecast day; their Ap from "
                          "the record's storm days; ln(density) linear in Ap through the nominal and an Ap = "
                          f"{STORM_TABLE_AP:g} NRLMSIS table; quiet days keep the forecast's Ap",
                "record": self.record, "rate_per_year": round(self.rate_per_year, 2),
                "storm_ap_p50_p90_p99": [round(float(x), 1) for x in q]}


@lru_cache(maxsize=1)
def storm_model_from_record() -> StormModel:
    """The storm-day rate and Ap distribution of the CelesTrak observed record (computed once per process)."""
    first, last = spaceweather.celestrak_coverage()
    prof = spaceweather.from_celestrak(first, (last - first).days + 1)
    obs = np.asarray(prof.ap_flag) == int(ValueFlag.OBSERVED)
    ap = np.asarray(prof.ap_daily_mean)[obs]
    ap = ap[np.isfinite(ap)]
    storms = ap[ap >= STORM_AP]
    rate = float(storms.size) / max(ap.size, 1) * 365.25
    return StormModel(rate, np.sort(storms), f"CelesTrak observed daily Ap, {ap.size} days from {first.isoformat()}")


def storm_model_for(spec: BudgetSpec) -> StormModel | None:
    if not spec.geomagnetic_storms:
        return None
    rec = storm_model_from_record()
    if spec.storm_rate_per_year is None:
        return rec
    return StormModel(float(spec.storm_rate_per_year), rec.ap_values, rec.record + " (Ap values); rate as requested")



def build_basis(spec: BudgetSpec, profile: SolarProfile, ln_scales: FloatArray) -> DriftBasis:
    """The basis in this process (no Dask), for tests and validation."""
    iso = spec.epoch.isoformat()
    geo = geometry_task(iso, spec.horizon_s, spec.sat, spec.ref)
    adot = [drag_task(profile, iso, spec.horizon_s, spec.sat, spec.ref, float(s)) for s in ln_scales]
    storm = (drag_task(profile, iso, spec.horizon_s, spec.sat, spec.ref, 0.0, storm_ap=STORM_TABLE_AP)
             if spec.geomagnetic_storms else None)
    return assemble_basis(geo, adot, ln_scales, storm=storm, ap_daily=_ap_daily(profile, spec))


def control_for(spec: BudgetSpec, sat: Satellite | None = None, noise: bool = True) -> FastControl:
    """The fast model's controller matching ``analytics.scenario``'s closed-loop defaults for ``spec``:
    the same smoothing windows (``Scenario.windows_s``), lockout, warm-up and spacing; nlp / nlp-mpc as
    ``planner.mpc.MpcSettings`` (no smoothing: a fit at the current time; 24 h lock-out and spacing)."""
    from analytics.scenario import Scenario

    ref = spec.ref
    s = sat or spec.sat
    period = 2 * math.pi / ref.u_dot
    sig_d, sig_v = nav_sigmas(spec)
    common: dict[str, Any] = {
              "deadband_m": float(spec.deadband_m), "requirement_m": float(spec.requirement_m or spec.deadband_m),
              "reference": ref, "gain_ctrl_per_s": drift_rate_change_per_delta_a(ref), "isp_s": s.isp_s,
              "nav_sigma_d_m": sig_d if noise else 0.0,
              "nav_sigma_ddot_mps": sig_v / SECONDS_PER_DAY if noise else 0.0,
              "magnitude_error_pct": spec.magnitude_error_pct if noise else 0.0,
              "pointing_sigma_rad": math.radians(spec.pointing_sigma_deg) if noise else 0.0,
              "drift0_m": float(spec.drift0_m)}
    if spec.strategy in ("nlp", "nlp-mpc"):
        mpc = spec.strategy == "nlp-mpc"
        return FastControl(strategy=spec.strategy, lockout_s=LOCKOUT_S, warmup_s=0.0, min_spacing_s=SECONDS_PER_DAY,
                           anticipation_s=0.0, top_latency_s=MPC_LATENCY_S if mpc else 0.0,
                           bottom_reserve_m=MPC_HYSTERESIS_FRACTION * 2.0 * spec.deadband_m if mpc else 0.0,
                           plan_horizon_s=MPC_HORIZON_S if mpc else None,
                           **common)
    profile_name = spec.profile if isinstance(spec.profile, str) else "user"
    sc = Scenario(law=spec.strategy, profile=profile_name, deadband_m=spec.deadband_m, step_m=spec.step_m)
    win_d, win_dd = sc.windows_s(period, DT_C_S)
    n_d, n_dd = window_samples(win_d, DT_C_S), window_samples(win_dd, DT_C_S)
    lag_d = 0.5 * n_d * DT_C_S if spec.smoothing_lag else 0.0
    lag_dd = lag_d + 0.5 * n_dd * DT_C_S if spec.smoothing_lag else 0.0
    constant = spec.strategy == "constant"
    return FastControl(strategy=spec.strategy, step_m=float(spec.step_m), lag_d_s=lag_d, lag_ddot_s=lag_dd,
                       lockout_s=0.0 if constant else LOCKOUT_S, warmup_s=win_d, min_spacing_s=period, **common)


# --------------------------------------------------------------------------------------------------
# Monte Carlo tasks
# --------------------------------------------------------------------------------------------------
def _year_edges(horizon_s: float) -> FloatArray:
    edges = list(np.arange(0.0, horizon_s, JULIAN_YEAR_S))
    edges.append(horizon_s)
    return np.array(edges)


def _fan_nodes(horizon_s: float) -> FloatArray:
    nodes = list(np.arange(0.0, horizon_s, MONTH_S))
    nodes.append(horizon_s)
    return np.array(nodes)


@dataclass(frozen=True)
class SampleErrors:
    """Per-sample error sizes besides the solar forecast: 1-sigma drag area x C_D and Isp (fractions, normal,
    truncated at 3 sigma), and the storm model (None: no storms)."""

    drag_sigma: float = 0.0
    isp_sigma: float = 0.0
    storms: StormModel | None = None


def sample_chunk_task(basis: DriftBasis, ctl: FastControl, horizon_s: float, seeds: Sequence[np.random.SeedSequence],
                      lead_days: FloatArray, model: ForecastErrorModel | None,
                      errors: SampleErrors | None = None) -> dict[str, FloatArray]:
    """Run the samples of ``seeds`` (each seeds its own generator) and return their summaries. Draw order per
    sample: the solar forecast error (if any), the drag and Isp factors, the storm days (if any), then the
    run's own draws (``simulate_fast``)."""
    err = errors or SampleErrors()
    forecast_days = np.isfinite(lead_days)
    edges = _year_edges(horizon_s)
    nodes = _fan_nodes(horizon_s)
    t_basis_days = np.arange(basis.n) * basis.step_s / SECONDS_PER_DAY
    out: dict[str, list[Any]] = {k: [] for k in ("propellant_kg", "dv_mps", "maneuvers", "delta_a_m",
                                                 "time_outside_band_s", "year_propellant_kg", "year_dv_mps",
                                                 "year_maneuvers", "cumulative_kg", "clipped", "drag_factor",
                                                 "isp_factor", "storm_days")}
    for ss in seeds:
        rng = np.random.default_rng(ss)
        ln_s_b = None
        clipped = 0.0
        if model is not None:
            eps_day = _solar_ln_scale(rng, model, lead_days)
            ln_s_b = np.interp(t_basis_days, np.arange(eps_day.size) + 0.5, eps_day)
            clipped = float(np.mean((ln_s_b < basis.ln_scales[0]) | (ln_s_b > basis.ln_scales[-1])))
        k_drag = 1.0 + err.drag_sigma * float(np.clip(rng.standard_normal(), -3.0, 3.0))
        k_isp = 1.0 + err.isp_sigma * float(np.clip(rng.standard_normal(), -3.0, 3.0))
        ln_f = np.full(basis.n, math.log(max(k_drag, 0.05)))
        n_storm = 0
        if err.storms is not None and err.storms.ap_values.size:
            u = rng.random(lead_days.size)
            pick = rng.integers(0, err.storms.ap_values.size, lead_days.size)
            storm = forecast_days & (u < err.storms.rate_per_year / 365.25)
            n_storm = int(np.count_nonzero(storm))
            ap_s = np.where(storm, err.storms.ap_values[pick], np.nan)
            ln_f = ln_f + storm_ln_factor(basis, ap_s)
        run = simulate_fast(basis, ctl, horizon_s, ln_s_b, rng, adot_ln_factor=ln_f, isp_factor=k_isp)
        py = run.per_year(edges)
        out["propellant_kg"].append(run.total_propellant_kg)
        out["dv_mps"].append(run.total_dv_mps)
        out["maneuvers"].append(float(run.maneuver_count))
        out["delta_a_m"].append(run.total_delta_a_m)
        out["time_outside_band_s"].append(run.time_outside_band_s)
        out["year_propellant_kg"].append(py["propellant_kg"])
        out["year_dv_mps"].append(py["dv_mps"])
        out["year_maneuvers"].append(py["maneuvers"])
        out["cumulative_kg"].append(run.cumulative_propellant(nodes))
        out["clipped"].append(clipped)
        out["drag_factor"].append(k_drag)
        out["isp_factor"].append(k_isp)
        out["storm_days"].append(float(n_storm))
    return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}


def nominal_task(basis: DriftBasis, ctl: FastControl, horizon_s: float) -> FastRun:
    return simulate_fast(basis, ctl, horizon_s, None, None)


# --------------------------------------------------------------------------------------------------
# the budget
# --------------------------------------------------------------------------------------------------
def _pct(x: FloatArray) -> dict[str, float]:
    p = np.percentile(x, PERCENTILES)
    return {"p50": float(p[0]), "p90": float(p[1]), "p99": float(p[2]), "mean": float(np.mean(x)),
            "min": float(np.min(x)), "max": float(np.max(x))}


@dataclass(frozen=True)
class BudgetResult:
    spec: BudgetSpec
    samples: dict[str, FloatArray]  # per-sample arrays (see sample_chunk_task)
    nominal: FastRun
    year_edges_s: FloatArray
    fan_nodes_s: FloatArray
    ln_scales: FloatArray
    wall_s: float
    provenance: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        s = self.samples
        spec = self.spec
        epoch = spec.epoch
        per_year = []
        for k in range(self.year_edges_s.size - 1):
            a, b = self.year_edges_s[k], self.year_edges_s[k + 1]
            per_year.append({
                "year": k + 1,
                "start": (epoch + timedelta(seconds=float(a))).isoformat(),
                "end": (epoch + timedelta(seconds=float(b))).isoformat(),
                "propellant_kg": _pct(s["year_propellant_kg"][:, k]),
                "dv_mps": _pct(s["year_dv_mps"][:, k]),
                "maneuvers": _pct(s["year_maneuvers"][:, k]),
                "nominal_propellant_kg": float(self.nominal.per_year(self.year_edges_s)["propellant_kg"][k]),
                "days": float(b - a) / SECONDS_PER_DAY,
            })
        fan = np.percentile(s["cumulative_kg"], FAN_PERCENTILES, axis=0)
        return {
            "propellant_kg": _pct(s["propellant_kg"]),
            "dv_mps": _pct(s["dv_mps"]),
            "maneuvers": _pct(s["maneuvers"]),
            "time_outside_band_s": _pct(s["time_outside_band_s"]),
            "time_outside_band_days": _pct(s["time_outside_band_s"] / SECONDS_PER_DAY),
            "probability_outside_band": float(np.mean(s["time_outside_band_s"] > 0.0)),
            "expected_days_outside_band": float(np.mean(s["time_outside_band_s"])) / SECONDS_PER_DAY,
            "per_year": per_year,
            "samples": int(s["propellant_kg"].size),
            "strategy": spec.strategy,
            "mission": {"years": spec.years, "start": epoch.isoformat(),
                        "end": (epoch + timedelta(seconds=spec.horizon_s)).isoformat()},
            "wall_s": self.wall_s,
            "nominal": {"propellant_kg": self.nominal.total_propellant_kg, "dv_mps": self.nominal.total_dv_mps,
                        "maneuvers": self.nominal.maneuver_count, "total_delta_a_m": self.nominal.total_delta_a_m,
                        "time_outside_band_s": self.nominal.time_outside_band_s},
            "cumulative_propellant_kg": {"t_days": [float(x) / SECONDS_PER_DAY for x in self.fan_nodes_s],
                                         "nominal": [float(v) for v in
                                                     self.nominal.cumulative_propellant(self.fan_nodes_s)],
                                         **{f"p{p:g}": [float(v) for v in row] for p, row in zip(FAN_PERCENTILES, fan,
                                                                                                 strict=True)}},
            "settings": spec.to_dict(),
            "provenance": self.provenance,
        }


def _versions() -> dict[str, str]:
    return package_versions("numpy", "scipy", "numba", "dask", "distributed")


def run_budget(spec: BudgetSpec, client: Any = None, progress: ProgressHook | None = None) -> BudgetResult:
    """The Monte Carlo budget of ``spec``: every input is validated (and the profile loaded) before any
    task runs. ``client``: a ``distributed.Client`` (None: everything in this process, same results).
    ``progress(done, total)`` is called as tasks complete."""
    t0 = time.perf_counter()
    profile = load_budget_profile(spec)
    epoch = spec.epoch
    iso = epoch.isoformat()
    n_days = int(math.ceil(spec.horizon_s / SECONDS_PER_DAY)) + 1
    lead = _forecast_lead_days(profile, epoch, n_days, source_flags=True)
    model = forecast_error_model() if spec.solar_uncertainty and np.isfinite(lead).any() else None
    ln_scales = _scale_grid(model, lead)
    storms = storm_model_for(spec) if np.isfinite(lead).any() else None
    errors = SampleErrors(spec.drag_sigma_pct / 100.0, spec.isp_sigma_pct / 100.0, storms)
    ap_daily = _ap_daily(profile, spec)
    ctl = control_for(spec)
    seeds = np.random.SeedSequence(spec.seed).spawn(spec.samples)
    chunks = [seeds[i:i + spec.chunk_size] for i in range(0, spec.samples, spec.chunk_size)]
    total = 1 + ln_scales.size + (storms is not None) + 1 + len(chunks)
    done = 0

    def tick() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total)

    prov: dict[str, Any] = {
        "profile": profile.provenance(),
        "fast_model": "mean-element D'' with analytic control (analytics/fast_model.py docstring); one continuous run "
                      "per sample over the whole mission (each year starts from the state the previous left)",
        "strategy_law": STRATEGY_LAWS[spec.strategy], "uncertainty": spec.uncertainty(),
        "forecast_error": model.to_dict() if model is not None else None,
        "geomagnetic_storms": storms.to_dict() if storms is not None else None,
        "fast_model_error": FAST_MODEL_ERROR.get(spec.strategy),
        "ln_scale_grid": [float(x) for x in ln_scales], "versions": _versions(),
        "lags_h": {"d": ctl.lag_d_s / 3600.0, "d_dot": ctl.lag_ddot_s / 3600.0}}
    sat, ref = spec.sat, spec.ref
    if client is None:
        geo = geometry_task(iso, spec.horizon_s, sat, ref)
        tick()
        adot = []
        for s in ln_scales:
            adot.append(drag_task(profile, iso, spec.horizon_s, sat, ref, float(s)))
            tick()
        storm_tab = None
        if storms is not None:
            storm_tab = drag_task(profile, iso, spec.horizon_s, sat, ref, 0.0, storm_ap=STORM_TABLE_AP)
            tick()
        basis = assemble_basis(geo, adot, ln_scales, BASIS_STEP_S, prov, storm_tab, ap_daily)
        nominal = nominal_task(basis, ctl, spec.horizon_s)
        tick()
        parts = []
        for ch in chunks:
            parts.append(sample_chunk_task(basis, ctl, spec.horizon_s, ch, lead, model, errors))
            tick()
    else:
        as_completed = importlib.import_module("distributed").as_completed
        prof_f = client.scatter(profile, broadcast=True)
        geo_f = client.submit(geometry_task, iso, spec.horizon_s, sat, ref, pure=False)
        adot_f = [client.submit(drag_task, prof_f, iso, spec.horizon_s, sat, ref, float(s), pure=False)
                  for s in ln_scales]
        storm_f = ([client.submit(drag_task, prof_f, iso, spec.horizon_s, sat, ref, 0.0, BASIS_STEP_S, STORM_TABLE_AP,
                                  pure=False)] if storms is not None else [])
        basis_f = client.submit(assemble_basis, geo_f, adot_f, ln_scales, BASIS_STEP_S, prov,
                                storm_f[0] if storm_f else None, ap_daily, pure=False)
        nominal_f = client.submit(nominal_task, basis_f, ctl, spec.horizon_s, pure=False)
        chunk_f = [client.submit(sample_chunk_task, basis_f, ctl, spec.horizon_s, ch, lead, model, errors, pure=False)
                   for ch in chunks]
        everything = [geo_f, *adot_f, *storm_f, nominal_f, *chunk_f]
        for _ in as_completed(everything):
            tick()
        nominal = nominal_f.result()
        parts = client.gather(chunk_f)
    samples = {k: np.concatenate([p[k] for p in parts], axis=0) for k in parts[0]}
    prov["clipped_fraction_of_days"] = float(np.mean(samples["clipped"]))
    return BudgetResult(spec, samples, nominal, _year_edges(spec.horizon_s), _fan_nodes(spec.horizon_s), ln_scales,
                        time.perf_counter() - t0, prov)


# --------------------------------------------------------------------------------------------------
# plots
# --------------------------------------------------------------------------------------------------
def fan_chart(result: BudgetResult, path: str) -> str:
    """PNG fan chart of cumulative propellant (P1-P99, P10-P90 bands, P50, the nominal) over time."""
    with open(path, "wb") as fh:
        fh.write(fan_chart_png(result.to_dict()))
    return path


def fan_chart_png(budget: dict[str, Any]) -> bytes:
    """The fan chart of a budget's JSON (``BudgetResult.to_dict()``: its ``cumulative_propellant_kg``
    percentiles and nominal run) as PNG bytes."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fan = budget.get("cumulative_propellant_kg")
    if not isinstance(fan, dict) or "t_days" not in fan:
        raise InputError("budget: no cumulative_propellant_kg percentiles (not a Monte Carlo budget)")
    t_years = np.asarray(fan["t_days"], dtype=float) * SECONDS_PER_DAY / JULIAN_YEAR_S
    q = [np.asarray(fan[f"p{p:g}"], dtype=float) for p in FAN_PERCENTILES]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.fill_between(t_years, q[0], q[4], color="tab:blue", alpha=0.18, label="P1-P99")
    ax.fill_between(t_years, q[1], q[3], color="tab:blue", alpha=0.35, label="P10-P90")
    ax.plot(t_years, q[2], color="tab:blue", lw=2, label="P50")
    nominal = fan.get("nominal")
    if nominal is not None:
        ax.plot(t_years, np.asarray(nominal, dtype=float), "k--", lw=1, label="nominal")
    st = budget.get("settings", {})
    ax.set_xlabel(f"years from {st.get('start', '?')}")
    ax.set_ylabel("cumulative propellant (kg)")
    ax.set_title(f"{st.get('strategy', '?')}, ±{float(st.get('deadband_m', math.nan)):g} m, "
                 f"{budget.get('samples', '?')} samples, seed {st.get('seed', '?')}")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def budget_report_html(budget: dict[str, Any], title: str = "Fuel budget") -> str:
    """A self-contained HTML page of a Monte Carlo budget: percentiles, per-year table, fan chart, provenance."""
    import base64
    import html
    import json

    def row(name: str, p: dict[str, float], fmt: str) -> str:
        return (f"<tr><td>{html.escape(name)}</td>" + "".join(f"<td>{fmt.format(p[k])}</td>"
                                                             for k in ("p50", "p90", "p99", "mean")) + "</tr>")

    png = base64.b64encode(fan_chart_png(budget)).decode("ascii")
    years = "".join(
        f"<tr><td>{y['year']}</td><td>{y['days']:.1f}</td><td>{y['propellant_kg']['p50']:.3f} / "
        f"{y['propellant_kg']['p90']:.3f} / {y['propellant_kg']['p99']:.3f}</td><td>{y['dv_mps']['p50']:.3f} / "
        f"{y['dv_mps']['p90']:.3f} / {y['dv_mps']['p99']:.3f}</td><td>{y['maneuvers']['p50']:.0f} / "
        f"{y['maneuvers']['p90']:.0f} / {y['maneuvers']['p99']:.0f}</td></tr>" for y in budget["per_year"])
    prov = html.escape(json.dumps(budget.get("provenance", {}), indent=1, default=str))
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title></head><body>"
        f"<h1>{html.escape(title)}</h1><p>{budget['samples']} samples, strategy {html.escape(str(budget['strategy']))}"
        f", {budget['mission']['start']} .. {budget['mission']['end']}. Probability of leaving the band "
        f"{budget['probability_outside_band']:.3f}; expected days outside {budget['expected_days_outside_band']:.2f}."
        "</p><table border='1'><tr><th>mission</th><th>P50</th><th>P90</th><th>P99</th><th>mean</th></tr>"
        + row("propellant (kg)", budget["propellant_kg"], "{:.3f}") + row("ΔV (m/s)", budget["dv_mps"], "{:.3f}")
        + row("maneuvers", budget["maneuvers"], "{:.0f}")
        + row("days outside the band", budget["time_outside_band_days"], "{:.2f}")
        + "</table><h2>Per year (P50 / P90 / P99)</h2><table border='1'><tr><th>year</th><th>days</th>"
        "<th>propellant kg</th><th>ΔV m/s</th><th>maneuvers</th></tr>" + years + "</table>"
        f"<h2>Cumulative propellant</h2><p><img id='fan-chart' alt='fan chart' src='data:image/png;base64,{png}'></p>"
        f"<h2>Provenance</h2><pre>{prov}</pre></body></html>")
