"""The out-of-plane part of a plan (``PlanRequest.ltdn_band_min``): LTDN drift of the case's state, the
planner's out-of-plane maneuvers (planner.ltdn_schedule), and the LTDN excursion they give.

Steps: (1) the local-time parabola of the case's mean state (models.ltdn: J2 rates, the truth's Sun and
Moon), its luni-solar rates averaged over the law's own cycle (iterated; capped at 10 years) with the local
time held at the cycle's mean (nominal + B/3 on the side the law spends it); (2) the schedule; (3) the
check: the piecewise parabola with the maneuvers plus the node-rate term of the in-plane plan's mean
semi-major-axis offsets (``∂Ω̇/∂a δa(t)`` from the strategy's drift prediction, when there is one). This is
the mean-element model, not the Cowell truth: the closed loop does not execute out-of-plane burns.
"""

from __future__ import annotations

import math

import numpy as np

from analytics.case import Case
from analytics.outcome import LtdnPlan, PlanOutcome
from analytics.schema import LtdnOut, PlanRequest
from models.constants import SECONDS_PER_DAY
from models.ltdn import MINUTES_PER_RAD, local_time_offset_min, ltdn_drift
from models.propagator import ForceModel, TruthPropagator
from planner.ltdn_law import conservative_from_drift
from planner.ltdn_schedule import plan_ltdn

YEAR_S = 365.25 * SECONDS_PER_DAY
MAX_SPAN_S = 10 * YEAR_S
MAX_POINTS = 2000


def ltdn_part(req: PlanRequest, outcome: PlanOutcome, sc: Case) -> LtdnPlan:
    band = req.ltdn_band_min
    if band is None:
        raise ValueError("ltdn_part: the request has no ltdn_band_min")
    xi = req.ltdn_drift_uncertainty
    prop = TruthPropagator(ForceModel(drag="none", third_body=True), sc.satellite, sc.epoch)
    nominal = sc.ref.ltdn_h
    drift = ltdn_drift(prop, sc.mean0, span_s=YEAR_S, hold_ltdn_h=nominal)
    span = YEAR_S
    for _ in range(2):  # the cycle's own span, at its mean local time
        side = -math.copysign(1.0, drift.l2_h_per_s2)  # the law's parabola spends its time on this side
        law = conservative_from_drift(drift, band, xi)
        span = min(MAX_SPAN_S, max(YEAR_S, law.nominal_interval_s))
        drift = ltdn_drift(prop, sc.mean0, span_s=span, hold_ltdn_h=(nominal + side * band / 180.0) % 24.0)
    k = drift.sensitivity.d_raan_dot_d_i * MINUTES_PER_RAD
    offset0 = float(local_time_offset_min(drift.ltdn0_h, nominal))
    bias0 = drift.l1_h_per_s * 60.0 / k
    sched = plan_ltdn(offset0_min=offset0, bias0_rad=bias0, i_dot_rad_per_s=drift.i_dot_rad_per_s,
                      gain_min_per_s_per_rad=k, d_raan_dot_d_i=drift.sensitivity.d_raan_dot_d_i,
                      half_band_min=band, horizon_s=sc.horizon_s, a_m=sc.ref.a_m, nodal_day_s=sc.ref.nodal_day_s,
                      u0_rad=float(sc.mean0.u_rad), u_dot_rad_s=float(sc.ref.u_dot),
                      mass_kg=sc.satellite.mass_kg, satellite=sc.satellite, xi=xi)
    t = sched.t_s
    offs = sched.offset_min.copy()
    method = ("mean-element model: the local-time parabola of models.ltdn (J2 secular rates; the truth's Sun and "
              "Moon, Gauss-averaged over the law's cycle) with the out-of-plane maneuvers")
    pred = outcome.prediction
    if pred is not None and np.asarray(pred.t_s).size > 1:
        ta = np.asarray(pred.t_s, dtype=float)
        da = np.asarray(pred.mean_a_offset_m, dtype=float)
        if np.all(np.isfinite(da)):
            integral = np.concatenate(([0.0], np.cumsum(0.5 * (da[1:] + da[:-1]) * np.diff(ta))))
            offs += drift.sensitivity.d_raan_dot_d_a * MINUTES_PER_RAD * np.interp(t, ta, integral)
            method += f", plus ∂Ω̇/∂a of the in-plane plan's mean-a offsets ({pred.model})"
    else:
        method += "; the in-plane plan gave no mean-a prediction (its node-rate term is left out)"
    bad = np.abs(offs) > band + 1e-6
    dt = np.diff(t)
    outside_days = float(np.sum(dt[bad[1:] | bad[:-1]])) / SECONDS_PER_DAY if t.size > 1 else 0.0
    keep = np.unique(np.round(np.linspace(0, t.size - 1, min(t.size, MAX_POINTS))).astype(int))
    report = LtdnOut(
        half_band_min=band, nominal_ltdn_h=nominal, initial_ltdn_h=drift.ltdn0_h, initial_offset_min=offset0,
        inclination_rate_deg_per_year=drift.i_dot_deg_per_year,
        ltdn_acceleration_min_per_day2=drift.l2_min_per_day2,
        law={**conservative_from_drift(drift, band, xi).to_dict(), "drift": drift.to_dict(),
             "averaged_over_days": span / SECONDS_PER_DAY},
        method=method, t_days=(t[keep] / SECONDS_PER_DAY).tolist(), offset_min=offs[keep].tolist(),
        max_excursion_min=float(np.max(np.abs(offs))), days_outside_band=outside_days,
        inside_band=not bool(np.any(bad)), message=sched.message,
    )
    return LtdnPlan(schedule=sched, report=report)
