"""Mission-life fuel budgets: a fast model of the controlled ground track, Monte Carlo over what is
uncertain (solar activity, execution, navigation), distributed on Dask.

The fast model
--------------
The closed loop (analytics/closed_loop.py) costs ~45 s per simulated year; a 1000-sample budget
needs something ~10^4 times cheaper. Under control the mean semi-major axis stays within a few
hundred metres of the reference, so the ground-track drift obeys, to first order about the
reference,

    D''(t) = D''_g(t) + c(t) * gamma' * a_dot(t),        D' jumps by gamma' * Delta a at a burn,

where ``D''_g`` is the drag-free part (luni-solar node and inclination drift through Omega_dot(i),
J2..J6 secular terms), ``a_dot`` the drag decay of the mean semi-major axis at the reference orbit,
``gamma' = dD'/da`` the mean-element model's sensitivity (0.5 % above Galski's Eq 13 gain, which the
controller uses) and ``c = m0 / m`` the ballistic-coefficient growth as propellant is burnt. Every
ingredient comes from ``models.mean_elements.MeanElementPropagator`` with the truth's density table
(NRLMSIS 2.1 on the profile): ``D''_g`` by the finite difference along the drag-free mean flow that
``planner.prediction.ddot_profile_from_mean_model`` uses, ``a_dot`` from ``rates()`` along the
reference (``planner.ddot.PhysicsDdot``'s geometry; the NRLMSIS table cut to the nodes the mean model
reads, ``reduced_truth``: the same values, 1/8 of the calls). With D'' piecewise linear on a 1 h grid the
drift between burns is integrated exactly (cubic arcs), so a year costs a few hundred numpy
operations.

The control is applied analytically, mirroring the closed loop's controllers:

* trigger (Galski Eqs 6-7): the *smoothed* D reaches D_max. The smoothers of Eqs 2-3 lag the truth
  by the mean age of their window: tau_D = N_D dt_C / 2 for D and tau_D + N_D' dt_C / 2 for D-dot
  (measured in the closed loop, moderate 60 days: 1.65 h and 5.0 h at +-3.9 km, 4.15 h and 14 h at
  +-100 m, as this formula gives). Burns are triggered when D(t - tau_D) reaches D_max (one step
  early, Eq 7), no sooner than the 24 h lockout, the warm-up after a restart and one orbit;
* size: ``galski`` = Galski Eq 12 with D-ddot at the maneuver, then Eq 13 (the paper's law,
  ``planner.galski.galski_delta_a_m``), with the lagged smoothed D and D-dot; ``kuga`` = Kuga
  Eq 11 offset for the decay rate at the maneuver minus the current offset (``planner.kuga.optimal``,
  as ``planner.kuga_control.KugaController``); ``constant`` = a fixed Delta a (no lockout, while the
  smoothed D-dot is above minus one step's change, as ``planner.galski.ConstantAmplitudeController``).
  Windows, lockout, warm-up and spacing are ``analytics.scenario``'s. The controller's D-ddot is a
  nowcast of the drag term (the current solar flux is observed when the burn is computed); the closed
  loop's ``PhysicsDdot`` also has the luni-solar terms (±4-9 m/day² with the half-month lunar period),
  which average out over the months a budget spans;
* nlp / nlp-mpc (stand-ins, no solve per sample): a burn when D reaches the top (nlp-mpc: lowered by
  the rise during its 6000 s execution latency), sized so that the arc's lowest point under the
  forecast D'' touches the bottom (nlp-mpc: 2.5 % of the band width above it) -- the structure of the
  minimum-fuel plan while D'' > 0 (with constant D'' it is Kuga's Eq 11 optimum). The forecast is the
  nominal profile's D'' with its drag part re-anchored on the observed/forecast decay ratio of the last
  3 days (a sample's solar, drag-area and storm errors are otherwise unknown to it). Re-planning is
  represented by checks of the current arc from the lock-out's end, each half-way to its predicted bottom
  (at least a day apart): when its predicted bottom
  leaves the band by more than 0.5 % of it, a correction (a lowering burn) puts it back at the reserve,
  as nlp-mpc's lowering burns do in the closed loop;
* execution: one tangential burn, Delta V = V Delta a / (2 a) (Galski Eq 14), with a magnitude error;
  propellant by the rocket equation with the mass decreasing burn after burn
  (``models.satellite.propellant_for_dv``). Kuga Eq 12 (the cycle) is *not* assumed: cycles follow
  from the integration, so a varying D'' and the lags are accounted for.

Accuracy: benchmarks/budget.py runs the fast model and the closed-loop truth simulator on the same
case (results in benchmarks/results/budget.md).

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
  perturbed profiles 0.25 apart in ln(scale) (``perturbed_f107``: F s, bending smoothly onto a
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
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, date, datetime, timedelta
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

from models import spaceweather
from models.constants import R_EARTH, SECONDS_PER_DAY
from models.drift import drift_rate_change_per_delta_a
from models.errors import InputError
from models.mean_elements import N_AVG, MeanElementPropagator
from models.propagator import DensitySource, ForceModel, TruthPropagator, vallado_exponential_table
from models.reference import ReferenceOrbit, reference_preset
from models.satellite import DEFAULT_PRESET, Satellite, propellant_for_dv
from models.satellite import preset as satellite_preset
from models.spaceweather import SolarProfile, ValueFlag
from models.truth import U_GRID, alt_grid_m, default_truth, initial_state_on_reference, radius_profile
from models.versions import package_versions
from planner import kuga
from planner.galski import galski_delta_a_m, window_samples

__all__ = [
    "MAX_SAMPLES",
    "MAX_YEARS",
    "STRATEGIES",
    "BudgetResult",
    "BudgetSpec",
    "DriftBasis",
    "FastControl",
    "FastRun",
    "ForecastErrorModel",
    "build_basis",
    "budget_report_html",
    "fan_chart",
    "fan_chart_png",
    "forecast_error_model",
    "run_budget",
    "simulate_fast",
]

FloatArray = npt.NDArray[np.float64]
ProgressHook = Callable[[int, int], None]  # (done, total) tasks

STRATEGIES = ("galski", "kuga", "constant", "nlp", "nlp-mpc")
# the fast model's law per strategy (stated in every budget's provenance)
STRATEGY_LAWS = {
    "galski": "Galski Eq 12 (D-ddot at the maneuver) + Eq 13, on the smoothed D and D-dot (their lags)",
    "kuga": "Kuga Eq 11 offset for the decay rate at the maneuver minus the current offset",
    "constant": "fixed step while the smoothed D-dot is above minus one step's change",
    "nlp": "stand-in for the optimal planner's burns: a burn at the band top sized so that the arc's lowest point "
           "under the forecast D'' touches the bottom (the structure of the minimum-fuel plan with D'' > 0), no "
           "reserves; the fast model, not an NLP solve per sample",
    "nlp-mpc": "stand-in for the receding-horizon NLP: as nlp, with nlp-mpc's reserves (the top lowered by the rise "
               "during the 6000 s execution latency, arcs after a burn kept 2.5 % of the band width above the "
               "bottom), 24 h lock-out; no closed loop per sample",
}
PROFILES = ("celestrak", *spaceweather.PRESET_NAMES)
MAX_SAMPLES = 10_000  # Monte Carlo samples per request (documented limit)
MAX_YEARS = 15.0  # years; CelesTrak monthly predictions end in 2041
JULIAN_YEAR_S = 365.25 * SECONDS_PER_DAY  # s, budget years are Julian years from the start
MONTH_S = JULIAN_YEAR_S / 12.0  # s, fan-chart and forecast-error step
BASIS_STEP_S = 3 * 3600.0  # s, mean-element evaluations of D''_g and a_dot
FINE_STEP_S = 3600.0  # s, the fast model's integration grid (D'' linear in between)
DT_C_S = 180.0  # s, the closed loop's observation interval (Galski's dt_C)
NAV_WARMUP_S = 21600.0  # s, the closed loop's navigator warm-up before the first observation
LOCKOUT_S = SECONDS_PER_DAY  # s, Galski & Orlando: no maneuver within 24 h of the previous one
RETRY_S = 3600.0  # s, a triggered but skipped command (Delta a <= 0) is retried this much later
LN_SCALE_SPACING = 0.25  # spacing of the NRLMSIS tables in ln(F10.7 scale)
LN_SCALE_HALF_SIGMAS = 4.0  # the tables span +-4 sigma of the largest forecast error of the horizon
F107_SOFT_FLOOR_SFU = 60.0  # sfu, perturbed F10.7 bends smoothly onto this floor (solar-minimum level)
F107_SOFT_CAP_SFU = 390.0  # sfu, ... and under this cap (NRLMSIS input limit 400 sfu)
SOFT_WIDTH_SFU = 5.0  # sfu, width of the smooth bends
F107_CAP_SFU = spaceweather.F107_RANGE_SFU[1]  # sfu, NRLMSIS input limit
REDUCED_ALT_MARGIN_M = 75e3  # m: the fast model's density table starts this far below the reference's a - R_E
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
STORM_TABLE_AP = 100.0  # the Ap of the storm NRLMSIS table (ln rho taken linear in Ap through it)
MPC_HYSTERESIS_FRACTION = 0.025  # planner.mpc.MpcSettings.hysteresis_fraction
MPC_LATENCY_S = 6000.0  # s, planner.mpc.MpcSettings.execution_latency_s
MAX_DELTA_A_M = 1000.0  # m, planner.mpc.MpcSettings.max_delta_a_m
# s, nlp laws: after a burn the arc's predicted bottom is checked at the lock-out's end, then this long after
# each check (the fast model's stand-in for re-planning every 6 h: a correction is decided on days of data)
ONE_MICROMETRE_M = 1e-6  # m, D on the band edge to round-off is inside it
CORRECTION_TOLERANCE = 0.005  # nlp laws: a correction when the predicted bottom is this fraction of the band below it
RATIO_WINDOW_S = 3 * SECONDS_PER_DAY  # s, nlp laws: the forecast is re-anchored on the decay of these last days
CHECK_MIN_S = SECONDS_PER_DAY  # s, nlp laws: the shortest interval between two checks of the current arc
# nlp / nlp-mpc estimate D and D-dot from a 2-day least-squares fit at the current time (no smoothing lag);
# its residual sigmas are assumed (not measured here: chosen so that navigation alone adds the ~2 burns a year
# at +-100 m the closed loop's nlp-mpc makes over the fast model's nominal run, 65 vs 63): 1 m and 1 m/day
NLP_NAV_SIGMAS = (1.0, 1.0)
PERCENTILES = (50.0, 90.0, 99.0)
# the fast model's measured error against closed-loop truth runs of the same law (benchmarks/results/budget.md,
# moderate/critical x +-3900/+-100 m and CelesTrak 2014/2019 at +-3900 m, 365 days, seed 1): fast - closed loop
# (nominal runs, forecast = truth): propellant difference in %, maneuver-count difference, days outside CL / fast
_CASES = ("moderate ±3900 m", "critical ±3900 m", "2014 ±3900 m", "2019 ±3900 m", "moderate ±100 m", "critical ±100 m")
FAST_MODEL_ERROR: dict[str, dict[str, Any]] = {
    law: {"method": "fast model's nominal run vs the closed-loop truth run of the same law (benchmarks/results/"
                    "budget.md, 2026-12-18): propellant % and count differences, fast - closed loop",
          "cases": list(_CASES), "propellant_diff_pct": prop, "count_diff": count, "days_outside_closed_loop": cl,
          "days_outside_fast": fast, "note": note}
    for law, prop, count, cl, fast, note in (
        ("nlp-mpc", [-0.07, -0.15, 0.67, -20.02, -0.46, -0.56], [0, 0, 0, -1, -2, -3], [0, 0, 0, 0, 0.53, 0.05],
         [0, 0, 0, 0, 0, 0], "2019 (solar minimum, 4-5 burns a year): one burn less at the year's end is -20 %; "
                             "its steady rate differs by -5.7 %"),
        ("galski", [-0.38, -1.88, -1.03, 2.17, -0.07, -0.45], [0, -1, 0, 0, -1, -2],
         [89.7, 66.0, 101.5, 118.8, 23.8, 33.2], [74.8, 50.0, 90.3, 113.9, 29.6, 54.4], ""),
        ("kuga", [1.85, 0.68, -6.00, 5.64, 0.07, -0.22], [0, -1, -1, 0, -2, -6], [42.4, 75.3, 60.9, 85.0, 24.6, 45.6],
         [74.8, 74.5, 90.5, 113.8, 29.1, 51.5], "2014/2019: a burn more or less at the year's end; steady rates "
                                                "within 1.2 %"),
        ("constant", [None, None, None, None, -2.55, None], [None, None, None, None, -18, None],
         [None, None, None, None, 285.9, None], [None, None, None, None, 94.1, None],
         "moderate ±100 m only; the closed loop's limit cycle far outside the band is not reproduced"),
    )
}
FAST_MODEL_ERROR["nlp"] = {**FAST_MODEL_ERROR["nlp-mpc"], "note": "nlp budgets run the nlp-mpc stand-in without its "
                           "reserves; measured here through nlp-mpc's closed loop (the rehearsal of nlp plans)"}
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


def _soft_limits(x: FloatArray) -> FloatArray:
    """A smooth clip to [F107_SOFT_FLOOR_SFU, F107_SOFT_CAP_SFU] (softplus of width SOFT_WIDTH_SFU)."""
    w = SOFT_WIDTH_SFU
    lo = F107_SOFT_FLOOR_SFU + w * np.logaddexp(0.0, (x - F107_SOFT_FLOOR_SFU) / w)
    return np.asarray(F107_SOFT_CAP_SFU - w * np.logaddexp(0.0, (F107_SOFT_CAP_SFU - lo) / w))


def perturbed_f107(f_sfu: FloatArray, scale: float | FloatArray) -> FloatArray:
    """F10.7 under a multiplicative forecast error: ``F + q(F s) - q(F)`` with q a smooth clip to
    [60, 390] sfu -- F s where the activity is well above the solar-minimum level, never below ~60 sfu
    (the observed minimum is ~62-65 sfu), exactly F for s = 1, and smooth in s (the density tables are
    interpolated in s)."""
    f = np.asarray(f_sfu, dtype=np.float64)
    out = f + _soft_limits(f * scale) - _soft_limits(f)
    return np.asarray(np.clip(out, spaceweather.F107_RANGE_SFU[0], F107_CAP_SFU))


def scaled_profile(profile: SolarProfile, scale: float) -> SolarProfile:
    """F10.7 and F10.7a under the multiplicative error ``scale`` (``perturbed_f107``)."""
    if scale == 1.0:
        return profile
    return profile.with_f107(perturbed_f107(profile.f107_sfu, scale), name=f"{profile.name} x{scale:.4g}",
                             flag=ValueFlag.SYNTHETIC, f107a_sfu=perturbed_f107(profile.f107a_sfu, scale))


# --------------------------------------------------------------------------------------------------
# the basis: D''_g, gamma', D'_0 and a_dot per solar scale, from the mean-element model
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DriftBasis:
    """Ingredients of the fast model on a uniform grid ``t = k step_s`` (s since the epoch)."""

    step_s: float
    ddot_g_mps2: FloatArray  # (n,) drag-free D''
    gain_per_s: float  # gamma' = dD'/da of the truth (mean-element) model, 1/s
    ln_scales: FloatArray  # (k,) ln of the F10.7 scale of each table
    adot_mps: FloatArray  # (k, n) drag decay rate of the mean a at the reference, initial mass (< 0)
    d0_m: float
    ddot0_mps: float  # D' at t = 0 on the reference (luni-solar node rate)
    mass0_kg: float
    provenance: dict[str, Any] = field(default_factory=dict)
    spline_c: FloatArray | None = None  # (4, k-1, n) cubic spline of ln(-a_dot) in ln(scale), per grid time
    storm_ln_ratio: FloatArray | None = None  # (n,) ln(a_dot at Ap = STORM_TABLE_AP / nominal a_dot), ln s = 0
    ap_daily: FloatArray | None = None  # (days,) the profile's daily Ap from the epoch

    @property
    def n(self) -> int:
        return int(self.ddot_g_mps2.size)

    @property
    def span_s(self) -> float:
        return (self.n - 1) * self.step_s


@lru_cache(maxsize=4)
def _reference_setup(epoch_iso: str, ref: ReferenceOrbit) -> tuple[ReferenceOrbit, Any, Any]:
    epoch = datetime.fromisoformat(epoch_iso)
    ini = initial_state_on_reference(ref, epoch)
    return ref, ini, radius_profile(ref, ini, epoch)


def _drift_rate(mp: MeanElementPropagator, ref: ReferenceOrbit, t: float, x: FloatArray) -> float:
    r = mp.rates(t, x)
    return float(R_EARTH * ((r[4] - ref.raan_dot) + (r[5] - ref.u_dot) / ref.revs_per_day))


def _grid(span_s: float, step_s: float) -> FloatArray:
    n = int(math.ceil(span_s / step_s)) + 2
    return np.arange(n, dtype=np.float64) * step_s


def geometry_task(epoch_iso: str, span_s: float, sat: Satellite, reference: ReferenceOrbit,
                  step_s: float = BASIS_STEP_S) -> dict[str, Any]:
    """Drag-free D'' along the drag-free mean flow (the finite difference of
    ``planner.prediction.ddot_profile_from_mean_model``), gamma' and D'_0."""
    ref, ini, rp = _reference_setup(epoch_iso, reference)
    epoch = datetime.fromisoformat(epoch_iso)
    mp = MeanElementPropagator(default_truth(sat, epoch, None, ref, ForceModel(drag="none")), rp)
    t = _grid(span_s, step_s)
    x0 = np.array(ini.mean.as_array(), dtype=np.float64)
    states = mp.propagate(x0, t)
    h = 600.0
    ddot = np.empty(t.size)
    for j in range(t.size):
        x = np.array(states[j], dtype=np.float64)
        x[0] = x0[0]
        xd = np.asarray(mp.rates(float(t[j]), x))
        tj = float(t[j])
        ddot[j] = (_drift_rate(mp, ref, tj + h, x + h * xd) - _drift_rate(mp, ref, tj - h, x - h * xd)) / (2 * h)
    da = 1.0
    xp, xm = x0.copy(), x0.copy()
    xp[0] += da
    xm[0] -= da
    gain = (_drift_rate(mp, ref, 0.0, xp) - _drift_rate(mp, ref, 0.0, xm)) / (2 * da)
    return {"ddot_g_mps2": ddot, "gain_per_s": gain, "ddot0_mps": _drift_rate(mp, ref, 0.0, x0),
            "mass0_kg": sat.mass_kg}


def reduced_truth(sat: Satellite, epoch: datetime, profile: SolarProfile, ref: ReferenceOrbit) -> TruthPropagator:
    """``models.truth.default_truth`` with the NRLMSIS table cut to what the mean-element model reads:
    its N_AVG arguments of latitude (every third node of the truth's 72-point u grid) and the altitude
    nodes from 75 km below the reference's a - R_E up (for CBERS from 700 km: it sits at ~770-800 km). The table is
    trilinear in (day, u, altitude), so at those u and altitudes the density is the truth table's
    (tests/analytics/test_budget.py checks it); it costs 1/8 of the NRLMSIS calls."""
    from models.atmosphere import build_density_table

    step = U_GRID.size // N_AVG
    if step * N_AVG != U_GRID.size:  # pragma: no cover - guards a change of either grid
        raise RuntimeError("the mean-element model's u samples are not nodes of the truth's density grid")
    u = U_GRID[::step]
    alt = alt_grid_m(ref)
    alt = alt[alt >= ref.a_m - R_EARTH - REDUCED_ALT_MARGIN_M]
    table = build_density_table(profile, ref.i_rad, ref.ltan_h, u, alt, version=2.1)
    density = DensitySource(logrho=np.ascontiguousarray(table.log_rho, dtype=float), expo=vallado_exponential_table(),
                            table_t0_s=(epoch - profile.start).total_seconds(), du=float(u[1] - u[0]),
                            alt0_m=float(alt[0]), dalt_m=float(alt[1] - alt[0]), provenance=table.provenance())
    return TruthPropagator(ForceModel(), sat, epoch, density)


def drag_task(profile: SolarProfile, epoch_iso: str, span_s: float, sat: Satellite, reference: ReferenceOrbit,
              ln_scale: float, step_s: float = BASIS_STEP_S, storm_ap: float | None = None) -> FloatArray:
    """a_dot (m/s) of the mean-element model at the reference state moved along the reference
    (``planner.ddot.PhysicsDdot``'s geometry), NRLMSIS table of the profile scaled by exp(ln_scale)
    (``storm_ap``: every 3-hourly ap set to this value, the storm table)."""
    ref, ini, rp = _reference_setup(epoch_iso, reference)
    epoch = datetime.fromisoformat(epoch_iso)
    prof = scaled_profile(profile, float(math.exp(ln_scale)))
    if storm_ap is not None:
        prof = prof.with_ap(np.full(prof.ap.shape, float(storm_ap)), name=f"{prof.name} ap={storm_ap:g}")
    mp = MeanElementPropagator(reduced_truth(sat, epoch, prof, ref), rp)
    t = _grid(span_s, step_s)
    x = np.array(ini.mean.as_array(), dtype=np.float64)
    out = np.empty(t.size)
    raan0, u0 = x[4], x[5]
    for j, tj in enumerate(t):
        x[4] = raan0 + ref.raan_dot * tj
        x[5] = u0 + ref.u_dot * tj
        out[j] = mp.rates(float(tj), x)[0]
    return out


def assemble_basis(geometry: dict[str, Any], adot: Sequence[FloatArray], ln_scales: FloatArray,
                   step_s: float = BASIS_STEP_S, provenance: dict[str, Any] | None = None,
                   storm: FloatArray | None = None, ap_daily: FloatArray | None = None) -> DriftBasis:
    a = np.vstack([np.asarray(x, dtype=np.float64) for x in adot])
    if np.any(~np.isfinite(a)) or np.any(a >= 0.0):
        raise RuntimeError("drag decay rate not negative/finite in the basis (density table problem)")
    ls = np.asarray(ln_scales, dtype=np.float64)
    spline = None
    if ls.size >= 3:
        from scipy.interpolate import CubicSpline

        spline = np.ascontiguousarray(CubicSpline(ls, np.log(-a), axis=0).c)
    storm_ln = None
    if storm is not None:
        st = np.asarray(storm, dtype=np.float64)
        if np.any(~np.isfinite(st)) or np.any(st >= 0.0):
            raise RuntimeError("storm-table drag decay rate not negative/finite")
        storm_ln = np.log(st / a[int(np.argmin(np.abs(ls)))])
    return DriftBasis(step_s, np.asarray(geometry["ddot_g_mps2"], dtype=np.float64), float(geometry["gain_per_s"]),
                      ls, a, 0.0, float(geometry["ddot0_mps"]), float(geometry["mass0_kg"]), dict(provenance or {}),
                      spline, storm_ln, None if ap_daily is None else np.asarray(ap_daily, dtype=np.float64))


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


def storm_ln_factor(basis: DriftBasis, storm_ap_daily: FloatArray) -> FloatArray:
    """ln(a_dot factor) on the basis grid of a sample's storm days (``storm_ap_daily``: Ap per day, NaN if quiet)."""
    if basis.storm_ln_ratio is None or basis.ap_daily is None:
        return np.zeros(basis.n)
    ap_nom = basis.ap_daily[: storm_ap_daily.size]
    w = np.where(np.isfinite(storm_ap_daily), (storm_ap_daily - ap_nom) / np.maximum(STORM_TABLE_AP - ap_nom, 1.0), 0.0)
    w = np.maximum(w, 0.0)
    day = np.minimum((np.arange(basis.n) * basis.step_s / SECONDS_PER_DAY).astype(int), w.size - 1)
    return np.asarray(w[day] * basis.storm_ln_ratio)


def build_basis(spec: BudgetSpec, profile: SolarProfile, ln_scales: FloatArray) -> DriftBasis:
    """The basis in this process (no Dask), for tests and validation."""
    iso = spec.epoch.isoformat()
    geo = geometry_task(iso, spec.horizon_s, spec.sat, spec.ref)
    adot = [drag_task(profile, iso, spec.horizon_s, spec.sat, spec.ref, float(s)) for s in ln_scales]
    storm = (drag_task(profile, iso, spec.horizon_s, spec.sat, spec.ref, 0.0, storm_ap=STORM_TABLE_AP)
             if spec.geomagnetic_storms else None)
    return assemble_basis(geo, adot, ln_scales, storm=storm, ap_daily=_ap_daily(profile, spec))


# --------------------------------------------------------------------------------------------------
# the fast controlled-drift model
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FastControl:
    """The analytic controller and execution of the fast model (see the module docstring)."""

    strategy: str
    deadband_m: float  # control limits +-deadband_m
    requirement_m: float  # evaluation band
    reference: ReferenceOrbit
    gain_ctrl_per_s: float  # Galski Eq 13 gain the controller uses
    isp_s: float
    step_m: float = 3.0
    lag_d_s: float = 0.0
    lag_ddot_s: float = 0.0
    lockout_s: float = LOCKOUT_S
    warmup_s: float = 0.0
    min_spacing_s: float = 0.0
    first_obs_s: float = NAV_WARMUP_S
    anticipation_s: float = DT_C_S  # Eq 7: one observation step ahead
    nav_sigma_d_m: float = 0.0
    nav_sigma_ddot_mps: float = 0.0
    magnitude_error_pct: float = 0.0
    pointing_sigma_rad: float = 0.0
    drag_scales_with_mass: bool = True
    top_latency_s: float = 0.0  # nlp-mpc: the top lowered by the rise during the execution latency
    bottom_reserve_m: float = 0.0  # nlp-mpc: arcs after a burn keep this above the bottom
    drift0_m: float = 0.0

    @property
    def ref(self) -> ReferenceOrbit:
        return self.reference

    @property
    def a_ref_m(self) -> float:
        return float(self.reference.a_m)

    @property
    def v_ref_mps(self) -> float:
        return float(self.reference.speed_mps)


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


@dataclass(frozen=True)
class FastRun:
    """One fast-model run: the executed burns and the evaluation of D against the requirement band."""

    t_s: FloatArray  # burn epochs
    delta_a_m: FloatArray  # executed (realised) Delta a
    dv_mps: FloatArray  # executed |Delta V|
    propellant_kg: FloatArray  # per burn (rocket equation, decreasing mass)
    time_outside_band_s: float
    max_drift_m: float
    min_drift_m: float
    horizon_s: float
    mass0_kg: float

    @property
    def maneuver_count(self) -> int:
        return int(self.t_s.size)

    @property
    def total_dv_mps(self) -> float:
        return float(self.dv_mps.sum())

    @property
    def total_propellant_kg(self) -> float:
        return float(self.propellant_kg.sum())

    @property
    def total_delta_a_m(self) -> float:
        return float(self.delta_a_m.sum())

    def per_year(self, edges_s: FloatArray) -> dict[str, FloatArray]:
        k = np.searchsorted(edges_s, self.t_s, side="right") - 1
        n = edges_s.size - 1
        k = np.clip(k, 0, n - 1)
        return {"maneuvers": np.bincount(k, minlength=n).astype(float),
                "dv_mps": np.bincount(k, self.dv_mps, minlength=n),
                "propellant_kg": np.bincount(k, self.propellant_kg, minlength=n)}

    def cumulative_propellant(self, nodes_s: FloatArray) -> FloatArray:
        c = np.concatenate(([0.0], np.cumsum(self.propellant_kg)))
        return np.asarray(c[np.searchsorted(self.t_s, nodes_s, side="right")])


def _cumulative(d: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    """Exact first and second integrals (zero at t = 0) of a piecewise-linear function on a uniform grid."""
    i1 = np.concatenate(([0.0], np.cumsum(0.5 * h * (d[:-1] + d[1:]))))
    i2 = np.concatenate(([0.0], np.cumsum(h * i1[:-1] + h * h * (2.0 * d[:-1] + d[1:]) / 6.0)))
    return i1, i2


def sample_adot(basis: DriftBasis, ln_scale_basis: FloatArray | None) -> FloatArray:
    """a_dot on the basis grid for a per-time ln(scale) (None: the nominal table ln s = 0)."""
    ls = basis.ln_scales
    if ln_scale_basis is None or ls.size == 1:
        j = int(np.argmin(np.abs(ls)))
        return np.asarray(basis.adot_mps[j])
    x = np.clip(ln_scale_basis, ls[0], ls[-1])
    lo = np.clip(np.searchsorted(ls, x, side="right") - 1, 0, ls.size - 2)
    cols = np.arange(basis.n)
    if basis.spline_c is None:  # two tables: linear in ln(scale)
        la = np.log(-basis.adot_mps)
        w = (x - ls[lo]) / (ls[lo + 1] - ls[lo])
        return np.asarray(-np.exp((1.0 - w) * la[lo, cols] + w * la[lo + 1, cols]))
    c = basis.spline_c
    dx = x - ls[lo]
    v = ((c[0, lo, cols] * dx + c[1, lo, cols]) * dx + c[2, lo, cols]) * dx + c[3, lo, cols]
    return np.asarray(-np.exp(v))


def simulate_fast(basis: DriftBasis, ctl: FastControl, horizon_s: float, ln_scale_basis: FloatArray | None = None,
                  rng: np.random.Generator | None = None, adot_ln_factor: FloatArray | None = None,
                  isp_factor: float = 1.0) -> FastRun:
    """The controlled drift over ``horizon_s`` (module docstring). ``ln_scale_basis``: per basis time the
    ln of the solar scale of this sample (None: nominal); ``rng``: execution and navigation draws
    (None: none). Draw order per arc: the D error; per burn: the D-dot error, the magnitude error, the
    two pointing errors (when ``pointing_sigma_rad`` > 0). ``adot_ln_factor``: per basis time, ln of the
    truth's drag factor of this sample (drag area x C_D, storms; the controllers' forecast does not have it);
    ``isp_factor``: this sample's Isp / nominal."""
    if horizon_s > basis.span_s + 1e-6:
        raise InputError(f"horizon_s: {horizon_s!r} s is outside the basis span [0, {basis.span_s!r}] s")
    h = FINE_STEP_S
    n = int(math.ceil(horizon_s / h)) + 2
    tf = np.arange(n) * h
    tb_grid = np.arange(basis.n) * basis.step_s
    dd_g = np.interp(tf, tb_grid, basis.ddot_g_mps2)
    adot_b = sample_adot(basis, ln_scale_basis)
    if adot_ln_factor is not None:
        adot_b = adot_b * np.exp(adot_ln_factor)
    adot = np.interp(tf, tb_grid, adot_b)
    gain = basis.gain_per_s
    dd_d = gain * adot  # drag D'' at the initial mass
    i1g, i2g = _cumulative(dd_g, h)
    i1d, i2d = _cumulative(dd_d, h)
    ref = ctl.ref
    band = ctl.deadband_m
    req = ctl.requirement_m
    sig_d = ctl.nav_sigma_d_m
    sig_v = ctl.nav_sigma_ddot_mps
    sig_x = ctl.magnitude_error_pct / 100.0
    sig_p = ctl.pointing_sigma_rad
    isp = ctl.isp_s * isp_factor
    noisy = rng is not None
    nlp_law = ctl.strategy in ("nlp", "nlp-mpc")
    if nlp_law:  # the planner's forecast: the nominal table (no sample error), re-anchored at each burn
        adot_f = np.interp(tf, tb_grid, sample_adot(basis, None))
        dd_f = gain * adot_f
        i1f, i2f = _cumulative(dd_f, h)
        s_truth, s_fore = np.cumsum(adot), np.cumsum(adot_f)

    def cell(t: float, d: FloatArray, i1: FloatArray, i2: FloatArray) -> tuple[float, float]:
        k = min(max(int(t // h), 0), n - 2)
        tau = t - k * h
        dk = d[k]
        sl = (d[k + 1] - dk) / h
        return (i1[k] + dk * tau + 0.5 * sl * tau * tau,
                i2[k] + i1[k] * tau + 0.5 * dk * tau * tau + sl * tau**3 / 6.0)

    mass = basis.mass0_kg
    c = 1.0
    t_b = 0.0
    d_b = basis.d0_m + ctl.drift0_m
    v_b = basis.ddot0_mps
    j1g, j2g = 0.0, 0.0
    j1d, j2d = 0.0, 0.0

    def d_at(t: float) -> float:
        a1, a2 = cell(t, dd_g, i1g, i2g)
        b1, b2 = cell(t, dd_d, i1d, i2d)
        dt = t - t_b
        return d_b + v_b * dt + (a2 - j2g - j1g * dt) + c * (b2 - j2d - j1d * dt)

    def v_at(t: float) -> float:
        a1, _ = cell(t, dd_g, i1g, i2g)
        b1, _ = cell(t, dd_d, i1d, i2d)
        return v_b + (a1 - j1g) + c * (b1 - j1d)

    def d_grid(k0: int, k1: int) -> FloatArray:
        dt = tf[k0:k1] - t_b
        return np.asarray(d_b + v_b * dt + (i2g[k0:k1] - j2g - j1g * dt) + c * (i2d[k0:k1] - j2d - j1d * dt))

    def crossing(level: float, s0: float, s_end: float) -> float | None:
        """First s in [s0, s_end] with D(s) >= level."""
        if d_at(s0) >= level:
            return s0
        k0 = int(math.floor(s0 / h)) + 1
        k_end = min(int(math.floor(s_end / h)) + 1, n)
        chunk = 240
        while k0 < k_end:
            k1 = min(k0 + chunk, k_end)
            seg = d_grid(k0, k1)
            hit = np.flatnonzero(seg >= level)
            if hit.size:
                k = k0 + int(hit[0])
                lo, hi = max(s0, (k - 1) * h), float(tf[k])
                d_lo, d_hi = d_at(lo), float(seg[hit[0]])
                s = lo + (hi - lo) * (level - d_lo) / (d_hi - d_lo) if d_hi > d_lo else hi
                for _ in range(3):  # Newton on the exact cubic, kept inside the bracket
                    v = v_at(s)
                    if v <= 0.0:
                        break
                    s = min(max(s - (d_at(s) - level) / v, lo), hi)
                return s if s <= s_end else None
            k0 = k1
            chunk *= 2
        return None

    times: list[float] = []
    das: list[float] = []
    dvs: list[float] = []
    dms: list[float] = []
    outside = 0.0
    d_max_seen, d_min_seen = -math.inf, math.inf

    def close_arc(t_end: float) -> None:
        nonlocal outside, d_max_seen, d_min_seen
        k0 = int(math.ceil(t_b / h))
        k1 = int(math.ceil(t_end / h)) if t_end < horizon_s else int(math.floor(horizon_s / h)) + 1
        if k1 > k0:
            seg = d_grid(k0, k1)
            outside += float(np.count_nonzero(np.abs(seg) > req + ONE_MICROMETRE_M)) * h
            d_max_seen = max(d_max_seen, float(seg.max()))
            d_min_seen = min(d_min_seen, float(seg.min()))

    t_restart = ctl.first_obs_s
    t_allowed = ctl.first_obs_s + ctl.warmup_s
    e_d = sig_d * rng.standard_normal() if noisy else 0.0  # type: ignore[union-attr]
    def size_min_fuel(t0: float, d0: float, v0: float, r: float, target: float, lo: float, hi: float,
                      bottom_only: bool = False) -> float:
        """Delta a in [lo, hi] that puts the arc's lowest point under the forecast D'' (drag part x r, the
        recent ratio of the observed to the forecast decay) at ``target``; NaN when Delta a = lo already
        brings the arc down to the target (no burn needed). ``bottom_only``: the lowest point of the arc
        without a burn instead."""
        a1g, a2g = cell(t0, dd_g, i1g, i2g)
        a1f, a2f = cell(t0, dd_f, i1f, i2f)
        k0 = min(int(t0 // h) + 1, n - 1)
        ddot_now = max(float(dd_g[k0] + c * r * dd_f[k0]), 1e-14)
        w_steps = max(int(3.0 * math.sqrt(4.0 * band / ddot_now) / h), 48)
        while True:
            k1 = min(k0 + w_steps, n)
            tau = tf[k0:k1] - t0
            arc = d0 + v0 * tau + (i2g[k0:k1] - a2g - a1g * tau) + c * r * (i2f[k0:k1] - a2f - a1f * tau)
            if k1 == n:  # beyond the grid: D'' held at its mean over the last 30 days, for 400 days
                m = max(n - 720, 0)
                dd_end = max(float(np.mean(dd_g[m:] + c * r * dd_f[m:])), 1e-14)
                v_end = v0 + (i1g[-1] - a1g) + c * r * (i1f[-1] - a1f)
                te = np.arange(1.0, 401.0) * SECONDS_PER_DAY
                arc = np.concatenate((arc, arc[-1] + v_end * te + 0.5 * dd_end * te * te))
                tau = np.concatenate((tau, tau[-1] + te))
            if bottom_only:
                j = int(np.argmin(arc))
                if k1 == n or j < tau.size - 1:
                    return float(arc[j])
                w_steps *= 2
                continue
            if float(np.min(arc + gain * lo * tau)) <= target:
                return math.nan  # Delta a = lo already reaches the target: no burn
            # f(x) = min_t(arc + gain x tau) - target is concave, piecewise linear and decreasing in x: Newton
            # from the left overshoots to the right of the root once, then converges monotonically (exact)
            da = lo
            for _ in range(30):
                j = int(np.argmin(arc + gain * da * tau))
                nxt = (target - arc[j]) / (gain * tau[j]) if tau[j] > 0.0 else hi
                nxt = min(max(nxt, lo), hi)
                if abs(nxt - da) < 1e-6:
                    da = nxt
                    break
                da = nxt
            if k1 == n or int(np.argmin(arc + gain * da * tau)) < tau.size - 1:
                return da
            w_steps *= 2

    def lag_of(t: float, tau: float) -> float:
        """Mean age of a smoother's window: tau once full, half the time since the restart before."""
        return min(tau, max(t - t_restart, 0.0) / 2.0)

    t_check = math.inf  # nlp laws: next check of the current arc's bottom (re-planning sees it leave the band)
    cached: tuple[Any, float | None] = (None, None)

    def ratio_at(t: float) -> float:
        """Observed / forecast decay over the last RATIO_WINDOW_S (the forecast re-anchored on recent data)."""
        k = min(int(t // h), n - 1)
        k0 = max(k - int(RATIO_WINDOW_S // h), 0)
        if k == k0:
            return float(adot[k] / adot_f[k])
        return float((s_truth[k] - s_truth[k0]) / (s_fore[k] - s_fore[k0]))

    while True:
        level = band - e_d
        s0 = max(t_b, t_allowed - lag_of(t_allowed, ctl.lag_d_s))
        key = (t_b, level, s0)
        if key != cached[0]:  # the same arc and level as the last pass (a check without a burn): same crossing
            s_c = crossing(level, s0, horizon_s)
            if s_c is not None and ctl.top_latency_s > 0.0:  # nlp-mpc: the top lowered by the rise in the latency
                s_c = crossing(level - max(v_at(s_c), 0.0) * ctl.top_latency_s, s0, horizon_s)
            cached = (key, s_c)
        s_c = cached[1]
        if s_c is None:
            t_trig = math.inf
        else:
            # invert s = t - lag(t): lag = min(tau, (t - t_restart)/2)
            t_full = s_c + ctl.lag_d_s
            t_cross = t_full if t_full - t_restart >= 2 * ctl.lag_d_s else 2 * s_c - t_restart
            t_trig = max(t_allowed, t_cross - ctl.anticipation_s)
        correction = nlp_law and t_check < min(t_trig, horizon_s)
        if correction:  # re-planning on the current arc: a correction if its predicted bottom leaves the band
            t_trig = t_check
            e_v = sig_v * rng.standard_normal() if noisy else 0.0  # type: ignore[union-attr]
            d_est, v_est = d_at(t_trig) + e_d, v_at(t_trig) + e_v
            if v_est >= 0.0:  # the arc has turned: no bottom ahead
                t_check = math.inf
                continue
            # the correction only when the predicted bottom leaves the band; it then aims at the reserve
            r_chk = ratio_at(t_trig)
            bottom = size_min_fuel(t_trig, d_est, v_est, r_chk, -band, 0.0, 0.0, bottom_only=True)
            leaves = bottom < -band - CORRECTION_TOLERANCE * band
            da = (size_min_fuel(t_trig, d_est, v_est, r_chk, -band + ctl.bottom_reserve_m, -MAX_DELTA_A_M, 0.0)
                  if leaves else math.nan)
            if not math.isfinite(da) or da >= 0.0:
                k_c = min(int(t_trig // h), n - 1)
                ddot_c = max(float(dd_g[k_c] + c * r_chk * dd_f[k_c]), 1e-14)
                # the next check half-way to the predicted bottom, at least a day on (re-planning matters most
                # near the bottom, where the arc's error has grown)
                t_check = t_trig + max(CHECK_MIN_S, 0.5 * (-v_est / ddot_c))
                continue
            w_x = rng.standard_normal() if noisy else 0.0  # type: ignore[union-attr]
        if t_trig >= horizon_s:
            break
        if not correction:
            d_est = d_at(max(t_trig - lag_of(t_trig, ctl.lag_d_s), t_b)) + e_d
            e_v = sig_v * rng.standard_normal() if noisy else 0.0  # type: ignore[union-attr]
            w_x = rng.standard_normal() if noisy else 0.0  # type: ignore[union-attr]
            v_est = v_at(max(t_trig - lag_of(t_trig, ctl.lag_ddot_s), t_b)) + e_v
        k_now = min(int(t_trig // h), n - 2)
        adot_now = float(adot[k_now] + (adot[k_now + 1] - adot[k_now]) * (t_trig - k_now * h) / h)
        if ctl.drag_scales_with_mass:
            adot_now *= c
        ddot_ctrl = ctl.gain_ctrl_per_s * adot_now  # nowcast of the drag D'' (no luni-solar term)
        if correction:
            pass
        elif nlp_law:
            da = size_min_fuel(t_trig, d_est, v_est, ratio_at(t_trig), -band + ctl.bottom_reserve_m, 0.0,
                               MAX_DELTA_A_M)
        elif ctl.strategy == "galski":
            da = galski_delta_a_m(d_est, v_est, ddot_ctrl, -band, ref)
        elif ctl.strategy == "kuga":
            target = kuga.optimal(adot_now, 2.0 * band, ctl.a_ref_m).offset_m if adot_now < 0 else math.nan
            da = target - v_est / ctl.gain_ctrl_per_s
        else:
            # planner.galski.ConstantAmplitudeController: steps only while the smoothed D-dot is above
            # minus one step's D-dot change (no wind-up once the track has turned back)
            da = ctl.step_m if v_est > ctl.gain_ctrl_per_s * ctl.step_m else math.nan
        if not (math.isfinite(da) and (da > 0.0 or correction)):
            t_allowed = t_trig + RETRY_S
            continue
        dv_cmd = ctl.v_ref_mps * da / (2.0 * ctl.a_ref_m)  # Galski Eq 14
        dv = abs(dv_cmd * (1.0 + sig_x * w_x))
        da_exec = math.copysign(2.0 * ctl.a_ref_m * dv / ctl.v_ref_mps, da)
        if noisy and sig_p > 0.0:  # thrust direction off by theta: the along-track part is cos(theta) of it
            da_exec *= math.cos(sig_p * math.hypot(rng.standard_normal(), rng.standard_normal()))  # type: ignore[union-attr]
        dm = propellant_for_dv(mass, dv, isp)
        # arc ends: evaluate, then start the next arc at the burn
        close_arc(t_trig)
        d_new = d_at(t_trig)
        v_new = v_at(t_trig) + gain * da_exec
        mass -= dm
        times.append(t_trig)
        das.append(da_exec)
        dvs.append(dv)
        dms.append(dm)
        t_b, d_b, v_b = t_trig, d_new, v_new
        c = basis.mass0_kg / mass if ctl.drag_scales_with_mass else 1.0
        j1g, j2g = cell(t_b, dd_g, i1g, i2g)
        j1d, j2d = cell(t_b, dd_d, i1d, i2d)
        t_restart = t_b
        t_allowed = t_b + max(ctl.lockout_s, ctl.warmup_s, ctl.min_spacing_s)
        t_check = t_b + ctl.lockout_s if nlp_law else math.inf
        e_d = sig_d * rng.standard_normal() if noisy else 0.0  # type: ignore[union-attr]
    close_arc(horizon_s)
    return FastRun(np.array(times), np.array(das), np.array(dvs), np.array(dms), outside, d_max_seen, d_min_seen,
                   horizon_s, basis.mass0_kg)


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
        "fast_model": "mean-element D'' with analytic control (analytics/budget.py docstring); one continuous run "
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
