"""The fast budget model: the controlled ground track under an analytic controller, ~10^4 times cheaper
than the closed loop (analytics/closed_loop.py), which analytics/budget.py runs once per Monte Carlo sample.

It holds the D'' basis (``DriftBasis``: the drag-free D''_g, the gain gamma' and a_dot per F10.7 scale from the
mean-element model; ``geometry_task``, ``drag_task``, ``assemble_basis``; the scaled solar profiles of the
tables, ``perturbed_f107``), the analytic controller and execution (``FastControl``) and the simulator
(``simulate_fast`` -> ``FastRun``). What is uncertain and how it is drawn (the forecast-error and storm models),
the request (``BudgetSpec``, and ``control_for`` / ``build_basis`` that map it onto this model), the Monte Carlo
tasks and the results live in analytics/budget.py.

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
reads, ``reduced_truth``: the same values, 1/8 of the calls). D'_0 is the mean-element model's plus the offset
a 5-day drag-free Cowell run from the closed loop's initial state shows (``truth_rate_offset``: 2-9 m/day with
the epoch's Sun and Moon, which the closed loop's navigation measures). With D'' piecewise linear on a 1 h grid
the drift between burns is integrated exactly (cubic arcs), so a year costs a few hundred numpy
operations.

The control is applied analytically, mirroring the closed loop's controllers:

* trigger (Galski Eqs 6-7): the *smoothed* D reaches D_max. The smoothers of Eqs 2-3 lag the truth
  by the mean age of their window: tau_D = N_D dt_C / 2 for D and tau_D + N_D' dt_C / 2 for D-dot
  (measured in the closed loop, moderate 60 days: 1.65 h and 5.0 h at +-3.9 km, 4.15 h and 14 h at
  +-100 m, as this formula gives). Burns are triggered when D(t - tau_D) reaches D_max (one step
  early, Eq 7), no sooner than the 24 h lockout, the warm-up after a restart and one orbit;
* size: ``galski`` = Galski Eq 12 with D-ddot at the maneuver, then Eq 13 (the paper's law,
  ``planner.galski.galski_delta_a_m``), with the lagged smoothed D and D-dot; ``kuga`` = Kuga
  Eq 11 offset for the mean decay rate over the cycle it predicts minus the current offset
  (``planner.kuga.optimal``, the fixed point of ``planner.kuga_control.KugaController._mean_decay_mps``);
  ``constant`` = a fixed Delta a (no lockout, while the smoothed D-dot is above minus one step's change, as
  ``planner.galski.ConstantAmplitudeController``). Windows, lockout, warm-up and spacing are
  ``analytics.scenario``'s. The controllers' D-ddot is the closed loop's ``PhysicsDdot`` with the luni-solar
  terms: the drag-free D''_g (±4-9 m/day² with the half-month lunar period; in a low-drag year such as 2019
  -1.5 of ~9 m/day² on average) plus the drag term as a nowcast (the current solar flux is observed when the
  burn is computed; Kuga's cycle mean takes the forecast's shape re-anchored on it);
* nlp / nlp-mpc (stand-ins, no solve per sample): a burn when D reaches the top (nlp-mpc: lowered by
  the rise during its 6000 s execution latency), sized so that the arc's lowest point under the
  forecast D'' touches the bottom (nlp-mpc: 2.5 % of the band width above it) -- the structure of the
  minimum-fuel plan while D'' > 0 (with constant D'' it is Kuga's Eq 11 optimum). nlp-mpc plans 90 days ahead
  (``MPC_HORIZON_S``): when that arc would outlast the horizon, one burn holds the band over it and the plan
  (cost ΣΔa + the Δa owed for the final drift rate, the same for every plan; the regularisation picks the
  smallest burn) brings the arc back to the top at the horizon's end (low-drag years: 2019's arcs ~85-97 days).
  The forecast is the nominal profile's D'' with its drag part re-anchored on the observed/forecast decay ratio
  of the last 3 days (a sample's solar, drag-area and storm errors are otherwise unknown to it). Re-planning is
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

Size (~790 lines, ~75 of them this docstring): ``simulate_fast`` is one function of ~300 lines on purpose:
its nested helpers (``d_at``, ``crossing``, ``size_min_fuel``, ...) share the current arc's state through the
closure, and the order of the random draws is part of the Monte Carlo's reproducibility; the basis and the
controller description are what it reads.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

from models import spaceweather
from models.constants import R_EARTH, SECONDS_PER_DAY
from models.errors import InputError
from models.mean_elements import N_AVG, MeanElementPropagator
from models.propagator import DensitySource, ForceModel, TruthPropagator, vallado_exponential_table
from models.reference import ReferenceOrbit
from models.satellite import Satellite, propellant_for_dv
from models.spaceweather import SolarProfile, ValueFlag
from models.truth import U_GRID, alt_grid_m, default_truth, initial_state_on_reference, radius_profile
from planner import kuga
from planner.galski import galski_delta_a_m

__all__ = [
    "BASIS_STEP_S",
    "FAST_MODEL_ERROR",
    "STRATEGY_LAWS",
    "DriftBasis",
    "FastControl",
    "FastRun",
    "assemble_basis",
    "drag_task",
    "geometry_task",
    "perturbed_f107",
    "reduced_truth",
    "sample_adot",
    "scaled_profile",
    "simulate_fast",
    "storm_ln_factor",
]

FloatArray = npt.NDArray[np.float64]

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
BASIS_STEP_S = 3 * 3600.0  # s, mean-element evaluations of D''_g and a_dot
FINE_STEP_S = 3600.0  # s, the fast model's integration grid (D'' linear in between)
DT_C_S = 180.0  # s, the closed loop's observation interval (Galski's dt_C)
NAV_WARMUP_S = 21600.0  # s, the closed loop's navigator warm-up before the first observation
LOCKOUT_S = SECONDS_PER_DAY  # s, Galski & Orlando: no maneuver within 24 h of the previous one
RETRY_S = 3600.0  # s, a triggered but skipped command (Delta a <= 0) is retried this much later
F107_SOFT_FLOOR_SFU = 60.0  # sfu, perturbed F10.7 bends smoothly onto this floor (solar-minimum level)
F107_SOFT_CAP_SFU = 390.0  # sfu, ... and under this cap (NRLMSIS input limit 400 sfu)
SOFT_WIDTH_SFU = 5.0  # sfu, width of the smooth bends
F107_CAP_SFU = spaceweather.F107_RANGE_SFU[1]  # sfu, NRLMSIS input limit
REDUCED_ALT_MARGIN_M = 75e3  # m: the fast model's density table starts this far below the reference's a - R_E
STORM_TABLE_AP = 100.0  # the Ap of the storm NRLMSIS table (ln rho taken linear in Ap through it)
MPC_HYSTERESIS_FRACTION = 0.025  # planner.mpc.MpcSettings.hysteresis_fraction
MPC_LATENCY_S = 6000.0  # s, planner.mpc.MpcSettings.execution_latency_s
MAX_DELTA_A_M = 1000.0  # m, planner.mpc.MpcSettings.max_delta_a_m
MPC_HORIZON_S = 90 * SECONDS_PER_DAY  # s, planner.mpc.MpcSettings.horizon_s
# s, nlp laws: after a burn the arc's predicted bottom is checked at the lock-out's end, then this long after
# each check (the fast model's stand-in for re-planning every 6 h: a correction is decided on days of data)
ONE_MICROMETRE_M = 1e-6  # m, D on the band edge to round-off is inside it
CORRECTION_TOLERANCE = 0.005  # nlp laws: a correction when the predicted bottom is this fraction of the band below it
RATIO_WINDOW_S = 3 * SECONDS_PER_DAY  # s, nlp laws: the forecast is re-anchored on the decay of these last days
CHECK_MIN_S = SECONDS_PER_DAY  # s, nlp laws: the shortest interval between two checks of the current arc
TRUTH_RATE_SPAN_S = 5 * SECONDS_PER_DAY  # s, the drag-free truth run that gives the initial D' (truth_rate_offset)
TRUTH_RATE_SAMPLE_S = 600.0  # s, ... its samples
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
        ("nlp-mpc", [-0.03, -0.58, 0.18, -0.48, 0.44, -0.91], [0, -1, 0, 0, -2, -5],
         [0.0, 0.0, 0.0, 0.0, 0.01, 1.35], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
         "critical ±3900 m: the closed loop's extra burn is a lowering correction after an early burn; at ±100 m the "
         "closed loop's corrections and days outside are its navigation's and forecast learning's, which the fast "
         "model's nominal run does not have"),
        ("galski", [-0.10, -0.04, -0.02, -6.69, -0.14, -0.12], [0, 0, 0, 0, 0, 0],
         [87.78, 77.88, 104.31, 121.36, 23.89, 33.16], [84.67, 40.79, 94.88, 92.79, 26.04, 35.42],
         "2019: Eq 12 takes D'' at the burn, whose half-month lunar term swings it by ~10 % a day in a low-drag "
         "year: a trigger 0.5 day apart (the mean-element D'' is 2-4 % off the truth's over an 80-day arc) gives "
         "a 3 % larger burn and the cycles drift apart"),
        ("kuga", [-0.21, -0.19, 0.00, -0.90, 0.07, 0.00], [0, 0, 0, 0, 0, 0],
         [43.80, 70.93, 58.55, 100.99, 24.60, 42.59], [42.67, 71.96, 56.71, 85.25, 29.29, 55.92], ""),
        ("constant", [None, None, None, None, 2.21, None], [None, None, None, None, 14, None],
         [None, None, None, None, 336.48, None], [None, None, None, None, 93.96, None],
         "moderate ±100 m only; the closed loop's limit cycle far outside the band is not reproduced"),
    )
}
FAST_MODEL_ERROR["nlp"] = {**FAST_MODEL_ERROR["nlp-mpc"], "note": "nlp budgets run the nlp-mpc stand-in without its "
                           "reserves; measured here through nlp-mpc's closed loop (the rehearsal of nlp plans)"}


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
    rate0 = _drift_rate(mp, ref, 0.0, x0)
    offset = truth_rate_offset(mp.truth, ini, ddot, rate0, step_s)
    return {"ddot_g_mps2": ddot, "gain_per_s": gain, "ddot0_mps": rate0 + offset, "mass0_kg": sat.mass_kg,
            "ddot0_truth_offset_mps": offset}


def truth_rate_offset(truth: TruthPropagator, ini: Any, ddot_g: FloatArray, rate0_mps: float,
                      step_s: float = BASIS_STEP_S) -> float:
    """The truth's initial D' less the mean-element model's (m/s): the orbit-averaged D of a drag-free Cowell run
    from the closed loop's initial state (``models.truth.initial_state_on_reference``) over TRUTH_RATE_SPAN_S,
    less the model's drag-free D (D'_0 t + the double integral of D''_g), fitted by a quadratic; its slope.

    The mean elements of the initial osculating state leave a drift-rate offset of a few m/day that depends on
    the epoch's Sun and Moon (measured, 5 days, drag-free: 2.1 m/day from 2001-01-01, 8.6 from 2014-01-01, 5.9
    from 2019-01-01; the D'' of the two agree to 0.01 m/day², and the runs with drag give the same slope to
    0.1 m/day). The closed loop's controllers measure the truth's D'; without the offset the first crossing of
    the band comes late (0.8 days in 2019, ~240 m of D at ±3.9 km)."""
    from analytics.targeting import execute

    tb = np.arange(ddot_g.size) * step_s
    span = min(TRUTH_RATE_SPAN_S, float(tb[-1]))
    run = execute(truth, ini.y0, ini.track, float(ini.mean.u_rad), (), span, sample_s=TRUTH_RATE_SAMPLE_S)
    _, i2 = _cumulative(np.asarray(ddot_g, dtype=np.float64), step_s)
    resid = np.asarray(run.drift_m) - (rate0_mps * run.t_s + np.interp(run.t_s, tb, i2))
    return float(np.polyfit(run.t_s, resid, 2)[1])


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

def storm_ln_factor(basis: DriftBasis, storm_ap_daily: FloatArray) -> FloatArray:
    """ln(a_dot factor) on the basis grid of a sample's storm days (``storm_ap_daily``: Ap per day, NaN if quiet)."""
    if basis.storm_ln_ratio is None or basis.ap_daily is None:
        return np.zeros(basis.n)
    ap_nom = basis.ap_daily[: storm_ap_daily.size]
    w = np.where(np.isfinite(storm_ap_daily), (storm_ap_daily - ap_nom) / np.maximum(STORM_TABLE_AP - ap_nom, 1.0), 0.0)
    w = np.maximum(w, 0.0)
    day = np.minimum((np.arange(basis.n) * basis.step_s / SECONDS_PER_DAY).astype(int), w.size - 1)
    return np.asarray(w[day] * basis.storm_ln_ratio)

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
    plan_horizon_s: float | None = None  # nlp-mpc: the receding horizon (planner.mpc.MpcSettings.horizon_s)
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
    # the controllers' forecast: the nominal table (no sample error); the nlp laws re-anchor it at each burn
    adot_f = np.interp(tf, tb_grid, sample_adot(basis, None))
    dd_f = gain * adot_f
    if nlp_law:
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
                      bottom_only: bool = False, bottom_target: bool = False) -> float:
        """Delta a in [lo, hi] that puts the arc's lowest point under the forecast D'' (drag part x r, the
        recent ratio of the observed to the forecast decay) at ``target``; NaN when Delta a = lo already
        brings the arc down to the target (no burn needed). ``bottom_only``: the lowest point of the arc
        without a burn instead. ``bottom_target`` (a burn at the top, nlp-mpc): at most the Delta a that brings the
        arc back to the top at the receding horizon's end (``FastControl.plan_horizon_s``)."""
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
            da_h = math.inf  # nlp-mpc: the burn that brings the arc back to the top at the plan's horizon
            if ctl.plan_horizon_s is not None and ctl.plan_horizon_s <= float(tau[-1]):
                d_h = float(np.interp(ctl.plan_horizon_s, tau, arc))
                da_h = (band - d_h) / (gain * ctl.plan_horizon_s)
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
                # a full-depth arc longer than the horizon: one burn holds the band over the whole horizon, and the
                # plan's smallest such burn returns the arc to the top at its end (MPC_HORIZON_S)
                return min(da, max(da_h, lo)) if bottom_target else da
            w_steps *= 2

    def ddot_forecast(t: FloatArray, ratio: float) -> FloatArray:
        """The controllers' D'' forecast at ``t``: drag-free part + the nominal drag part x ``ratio``."""
        return np.asarray(np.interp(t, tf, dd_g) + ratio * np.interp(t, tf, dd_f))

    def kuga_mean_decay(t0: float, ddot_now: float, adot_now: float) -> float:
        """``planner.kuga_control.KugaController._mean_decay_mps``: Eq 12's mean decay rate between the maneuvers,
        the forecast D'' averaged over the cycle it predicts (fixed point from the nowcast, 4 passes, 49 points),
        over Galski's Eq 13 gain. The forecast's drag part is re-anchored on the nowcast."""
        if not ddot_now > 0.0:
            return math.nan
        k0 = min(int(t0 // h), n - 1)
        ratio = adot_now / float(adot_f[k0]) if adot_f[k0] < 0.0 else 1.0
        dd = ddot_now
        for _ in range(4):
            cycle = kuga.optimal(dd / ctl.gain_ctrl_per_s, 2.0 * band, ctl.a_ref_m).interval_s
            dd = float(np.mean(np.maximum(ddot_forecast(t0 + np.linspace(0.0, cycle, 49), ratio), 1e-12)))
        return dd / ctl.gain_ctrl_per_s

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
        # the controllers' D'' (planner.ddot.PhysicsDdot with the luni-solar terms, as analytics.scenario builds it):
        # the whole D'' of the mean-element model at the reference, the drag part a nowcast (the current flux)
        if ctl.drag_scales_with_mass:  # the nowcast is of the observed decay
            adot_now *= c
        ddot_g_now = float(dd_g[k_now] + (dd_g[k_now + 1] - dd_g[k_now]) * (t_trig - k_now * h) / h)
        ddot_ctrl = ddot_g_now + gain * adot_now
        if correction:
            pass
        elif nlp_law:
            da = size_min_fuel(t_trig, d_est, v_est, ratio_at(t_trig), -band + ctl.bottom_reserve_m, 0.0,
                               MAX_DELTA_A_M, bottom_target=True)
        elif ctl.strategy == "galski":
            da = galski_delta_a_m(d_est, v_est, ddot_ctrl, -band, ref)
        elif ctl.strategy == "kuga":
            decay = kuga_mean_decay(t_trig, ddot_ctrl, adot_now)
            target = kuga.optimal(decay, 2.0 * band, ctl.a_ref_m).offset_m if decay < 0 else math.nan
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
