"""Open-loop verification of a plan in the truth simulator: the plan's burns executed as planned
(no feedback), the ground track evaluated from the orbit-averaged truth elements.

:func:`open_loop_truth_verifier` is the verifier registered with the plan path: besides the band figures its
summary carries the truth D(t) itself, thinned to at most ``MAX_CURVE_POINTS`` samples, as
``summary[SERIES_KEY] = {"t_days": [...], "drift_m": [...]}``: the plan report draws it next to the plan's D(t)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from datetime import timedelta

import numpy as np

from analytics.case import build_case
from analytics.outcome import PlanOutcome
from analytics.schema import PlanRequest, VerificationOut
from models.propagator import Burn
from models.truth import default_truth, frozen_point_averaged
from planner.plan import Maneuver

SERIES_KEY = "drift_series"  # verification.summary[SERIES_KEY] = {"t_days": [...], "drift_m": [...]}
MAX_CURVE_POINTS = 1000


def _curve(t_s: np.ndarray, d_m: np.ndarray) -> dict[str, list[float]]:
    n = int(t_s.size)
    keep = np.unique(np.round(np.linspace(0, n - 1, min(n, MAX_CURVE_POINTS))).astype(int)) if n else np.arange(0)
    ok = [int(k) for k in keep if math.isfinite(float(d_m[k])) and math.isfinite(float(t_s[k]))]
    return {"t_days": [float(t_s[k]) / 86400.0 for k in ok], "drift_m": [float(d_m[k]) for k in ok]}


def _same_burns(done: Sequence[Burn], maneuvers: Sequence[Maneuver], u0_rad: float, u_rate: float) -> bool:
    """Whether a truth run executed exactly the burns ``maneuvers`` make (times and RTN ΔV, bit for bit)."""
    from analytics.targeting import maneuver_burns

    want = sorted((b for m in maneuvers for b in maneuver_burns(m, u0_rad, u_rate)), key=lambda b: b.t_s)
    return len(want) == len(done) and all(
        a.t_s == b.t_s and np.array_equal(a.dv_rtn_mps, b.dv_rtn_mps) for a, b in zip(want, done, strict=True))


def open_loop_truth_verifier(req: PlanRequest, outcome: PlanOutcome) -> VerificationOut:
    """The plan's burns executed open loop in the truth (``analytics.targeting.execute``, the one executor):
    D against the band and the mean e against the tolerance around the frozen point."""
    from analytics.targeting import execute

    sc = outcome.scenario or build_case(req, with_profile=True)
    if sc.profile is None:
        return VerificationOut(status="not-available", method="open-loop truth",
                               message="no solar profile: the truth atmosphere cannot be driven")
    u0 = float(sc.mean0.u_rad)
    run = outcome.truth_run
    if run is None or not _same_burns(run.burns, outcome.plan.maneuvers, u0, sc.ref.u_dot):
        prop = default_truth(sc.satellite, sc.epoch, sc.profile, sc.ref)
        run = execute(prop, sc.y0, sc.track, u0, outcome.plan.maneuvers, sc.horizon_s, e0_dev=sc.e0_dev)
    lo, hi = sc.band_m
    d, t = run.drift_m, run.t_s
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    bad = (d < lo) | (d > hi)
    out_s = float(np.count_nonzero(bad)) * dt
    # e against the truth's own frozen point, in the same orbit-averaged elements (models.truth)
    cx, cy = frozen_point_averaged(sc.ref, sc.epoch)
    e_dev = np.hypot(np.asarray(run.ex) - cx, np.asarray(run.ey) - cy)
    e_end = float(e_dev[-1])
    e_ok = e_end <= sc.eccentricity_tolerance
    summary: dict[str, object] = {
        "max_drift_m": float(d.max()), "min_drift_m": float(d.min()), "time_outside_band_s": out_s,
        "days_outside_band": out_s / 86400.0, "burns": len(run.burns),
        "total_dv_mps": float(sum(abs(b.dv_rtn_mps[1]) for b in run.burns)),
        "eccentricity_deviation_end": e_end, "eccentricity_deviation_max": float(e_dev.max()),
        "truth_frozen_eccentricity": [cx, cy],
        "eccentricity_tolerance": sc.eccentricity_tolerance,
    }
    if bad.any():
        k = int(np.argmax(bad))
        worst = float(max(d.max() - hi, lo - d.min()))
        summary["first_exit_epoch"] = (sc.epoch + timedelta(seconds=float(t[k]))).isoformat()
        summary["worst_excess_m"] = worst
    summary["eccentricity_within_tolerance"] = e_ok
    passed = not bad.any() and e_ok
    msg = ("the planned burns keep the truth ground track inside the band" if not bad.any() else
           f"the truth ground track leaves the band for {out_s / 86400:.2f} days, first at "
           f"{summary['first_exit_epoch']}, by up to {summary['worst_excess_m']:.0f} m")
    msg += (f"; the mean e vector ends {e_end:.2e} from the truth's frozen point "
            f"({'within' if e_ok else 'beyond'} the tolerance {sc.eccentricity_tolerance:.2e})")
    return VerificationOut(
        status="passed" if passed else "failed",
        method="open-loop truth (Cowell J2..J6, NRLMSIS 2.1, Sun+Moon): the plan's burns at their listed times, "
               "D and e orbit-averaged; e against the truth's frozen point (models.truth.frozen_point_averaged)",
        summary={**summary, SERIES_KEY: _curve(np.asarray(t), np.asarray(d))}, message=msg)
