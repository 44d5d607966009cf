"""Open-loop verification of a plan in the truth simulator: the plan's burns executed as planned
(no feedback), the ground track evaluated from the orbit-averaged truth elements.

:func:`open_loop_truth_verifier` is the verifier registered with the plan path: besides the band figures its
summary carries the truth D(t) itself, thinned to at most ``MAX_CURVE_POINTS`` samples, as
``summary[SERIES_KEY] = {"t_days": [...], "drift_m": [...]}``: the plan report draws it next to the plan's D(t)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from analytics.case import build_case
from analytics.outcome import PlanOutcome
from analytics.schema import PlanRequest, VerificationOut
from models.drift import ReferenceTrack
from models.elements import nonsingular_arrays
from models.propagator import Burn, TruthPropagator, orbit_average
from models.reference import ReferenceOrbit
from models.truth import default_truth
from planner.plan import Maneuver

SERIES_KEY = "drift_series"  # verification.summary[SERIES_KEY] = {"t_days": [...], "drift_m": [...]}


@dataclass(frozen=True)
class OpenLoopResult:
    t_s: np.ndarray
    drift_m: np.ndarray
    burns: tuple[Burn, ...]
    summary: dict[str, float | int]


def burn_schedule(prop: TruthPropagator, y0: np.ndarray, ref: ReferenceOrbit,
                  maneuvers: Sequence[Maneuver]) -> tuple[Burn, ...]:
    """Each maneuver's burns at the first passes of u1 (and then u2) at or after its epoch, tangential."""
    st = prop.stepper(y0)
    burns: list[Burn] = []
    for m in sorted(maneuvers, key=lambda x: x.epoch_s):
        y = st.advance_to(max(m.epoch_s, st.t))
        u_now = float(nonsingular_arrays(y[None, :])["u"][0])
        t1 = st.t + ((m.u1_rad - u_now) % (2 * math.pi)) / ref.u_dot
        for t_b, dv in ((t1, m.dv1_mps), (t1 + ((m.u2_rad - m.u1_rad) % (2 * math.pi)) / ref.u_dot, m.dv2_mps)):
            if dv != 0.0:
                st.advance_to(t_b)
                st.apply_impulse(np.array([0.0, dv, 0.0]))
                burns.append(Burn(t_b, np.array([0.0, dv, 0.0])))
    return tuple(burns)


def verify_open_loop(prop: TruthPropagator, y0: np.ndarray, ref: ReferenceOrbit, track: ReferenceTrack,
                     maneuvers: Sequence[Maneuver], horizon_s: float, band_m: tuple[float, float],
                     sample_s: float = 120.0) -> OpenLoopResult:
    burns = burn_schedule(prop, y0, ref, maneuvers)
    period = 2 * math.pi / ref.u_dot
    t_all = np.arange(0.0, horizon_s + period + sample_s, sample_s)
    states, _ = prop.propagate(y0, t_all, burns)
    el = nonsingular_arrays(states)
    keep = t_all <= horizon_s
    d_all = track.drift_m(t_all, orbit_average(t_all, el["raan"], period), orbit_average(t_all, el["u"], period))
    d = d_all[keep]
    lo, hi = band_m
    outside = float(np.sum((d < lo) | (d > hi)) * sample_s)
    summary: dict[str, float | int] = {
        "max_drift_m": float(d.max()), "min_drift_m": float(d.min()), "time_outside_band_s": outside,
        "burns": len(burns), "total_dv_mps": float(sum(abs(b.dv_rtn_mps[1]) for b in burns)),
    }
    return OpenLoopResult(t_all[keep], d, burns, summary)



MAX_CURVE_POINTS = 1000


def _curve(t_s: np.ndarray, d_m: np.ndarray) -> dict[str, list[float]]:
    n = int(t_s.size)
    keep = np.unique(np.round(np.linspace(0, n - 1, min(n, MAX_CURVE_POINTS))).astype(int)) if n else np.arange(0)
    ok = [int(k) for k in keep if math.isfinite(float(d_m[k])) and math.isfinite(float(t_s[k]))]
    return {"t_days": [float(t_s[k]) / 86400.0 for k in ok], "drift_m": [float(d_m[k]) for k in ok]}


def open_loop_truth_verifier(req: PlanRequest, outcome: PlanOutcome) -> VerificationOut:
    sc = outcome.scenario or build_case(req, with_profile=True)
    if sc.profile is None:
        return VerificationOut(status="not-available", method="open-loop truth",
                               message="no solar profile: the truth atmosphere cannot be driven")
    prop = default_truth(sc.satellite, sc.epoch, sc.profile, sc.ref)
    res = verify_open_loop(prop, sc.y0, sc.ref, sc.track, outcome.plan.maneuvers, sc.horizon_s, sc.band_m)
    inside = res.summary["time_outside_band_s"] == 0.0
    return VerificationOut(
        status="passed" if inside else "failed", method="open-loop truth (Cowell J2..J6, NRLMSIS 2.1, Sun+Moon)",
        summary={**res.summary, SERIES_KEY: _curve(np.asarray(res.t_s), np.asarray(res.drift_m))},
        message="the planned burns keep the truth ground track inside the band" if inside else
        f"the truth ground track leaves the band for {res.summary['time_outside_band_s'] / 86400:.2f} days")
