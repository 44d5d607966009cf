"""Closed-loop rehearsal of a plan: the re-planning process an operator would fly, on the truth.

nlp-mpc (``planner.mpc``) with the plan's band re-plans from the on-board navigator's estimate
(``analytics.navigator``, fed by noisy GPS fixes) on the Cowell truth with NRLMSIS drag on the request's
profile, with 1-σ burn-magnitude execution errors (``rehearsal.magnitude_error_pct``, default 2 %; the controller knows
the σ and keeps a reserve for it, ``analytics.scenario.RESERVE_PER_SIGMA``), and
with a D'' forecast computed from a solar profile that differs from the truth by the request's stated
error (F10.7 scale, phase shift). The seed is the request's: the rehearsal is deterministic. The figures
are the process's, not the uploaded plan's: they say how the band is held when the forecast, the
navigation and the burns are not perfect.

The simulator starts from the case's own osculating state with D measured on the case's reference track
(``analytics.case.build_case``: D(0) is the request's or the state's D), for every kind of initial state.
"""

from __future__ import annotations

import time

import numpy as np

from analytics.case import Case
from analytics.schema import PlanRequest, RehearsalOut
from models.constants import SECONDS_PER_DAY

MIN_DAYS = 0.1


def _not_run(message: str) -> RehearsalOut:
    return RehearsalOut(status="not-run", method="none", message=message)


def rehearse(req: PlanRequest, case: Case) -> RehearsalOut:
    """nlp-mpc in the closed loop over the plan's horizon (see the module docstring)."""
    from analytics.closed_loop import SimulationConfig, simulate
    from analytics.scenario import RESERVE_PER_SIGMA, build_controller, ddot_model
    from analytics.scenario import Scenario as LoopScenario

    opts = req.rehearsal
    if req.horizon_days < MIN_DAYS or case.profile is None:
        return _not_run(f"horizon {req.horizon_days:g} days is shorter than the closed loop's {MIN_DAYS:g} days")
    t0 = time.perf_counter()
    ref = case.ref
    lo, hi = case.band_m
    forecast = case.profile
    shift = int(round(opts.forecast_shift_days))
    if shift:  # day j of the forecast is the truth's day j + shift (rolled: the same days are covered)
        forecast = forecast.replace(**{k: np.roll(getattr(forecast, k), -shift, axis=0) for k in
                                       ("f107_sfu", "f107a_sfu", "ap", "kp", "f107_flag", "ap_flag")})
    if opts.forecast_scale != 1.0 or shift:
        forecast = forecast.scaled(f107_factor=opts.forecast_scale,
                                   name=f"{forecast.name}@scale={opts.forecast_scale:g},shift={shift}d")
    lsc = LoopScenario(law="nlp-mpc", profile="request", deadband_m=0.5 * (hi - lo), days=req.horizon_days,
                       navigation=True, epoch=case.epoch, seed=opts.seed,
                       magnitude_error_pct=opts.magnitude_error_pct, execution_reserve=True)
    ddot = ddot_model(lsc.ddot, forecast, case.satellite, ref, case.epoch, lsc.days)
    controller = build_controller(lsc, ref, ddot, limits_m=(lo, hi))
    cfg = SimulationConfig(days=req.horizon_days, deadband_m=max(abs(lo), abs(hi)), navigation=True,
                           seed=opts.seed, magnitude_error_pct=opts.magnitude_error_pct)
    res = simulate(cfg, controller, case.profile, case.satellite, ref, case.epoch, forecast_profile=forecast,
                   initial=(case.y0, case.track))
    d = np.asarray(res.samples.true_drift_m, dtype=float)
    outside_s = float(np.count_nonzero((d < lo) | (d > hi))) * cfg.dt_c_s
    s = res.summary
    passed = outside_s == 0.0
    return RehearsalOut(
        status="passed" if passed else "failed",
        method=("closed loop (analytics.closed_loop.simulate): nlp-mpc re-planning on the navigator's estimate; "
                f"truth Cowell J2..J6 + NRLMSIS 2.1 + Sun/Moon; GPS noise; {opts.magnitude_error_pct:g} % burn "
                f"magnitude error (the controller keeps a reserve for it: {RESERVE_PER_SIGMA:g} σ of the band width on "
                f"arcs after a burn); controller forecast F10.7 x{opts.forecast_scale:g}, "
                f"shifted {opts.forecast_shift_days:g} days"),
        seed=opts.seed, maneuver_count=int(s["maneuver_count"]), time_outside_band_s=outside_s,
        propellant_kg=float(s["propellant_kg"]), total_dv_mps=float(s["total_dv_mps"]),
        min_drift_m=float(d.min()), max_drift_m=float(d.max()), wall_s=time.perf_counter() - t0,
        message=(f"the re-planning process holds the band: {int(s['maneuver_count'])} maneuvers" if passed else
                 f"the re-planning process leaves the band for {outside_s / SECONDS_PER_DAY:.2f} days "
                 f"(D in [{d.min():.0f}, {d.max():.0f}] m)"))
