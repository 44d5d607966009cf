"""Open-loop verification of a plan in the truth simulator: the plan's burns executed as planned
(no feedback), the ground track evaluated from the orbit-averaged truth elements.

:func:`open_loop_truth_verifier` is the verifier registered with the plan path: besides the band figures its
summary carries the truth D(t) itself, thinned to at most ``MAX_CURVE_POINTS`` samples, as
``summary[SERIES_KEY] = {"t_days": [...], "drift_m": [...]}``: the plan report draws it next to the plan's D(t).

With an LTDN band (``PlanRequest.ltdn_band_min``) the out-of-plane node burns of the plan
(``analytics.ltdn_plan.out_of_plane_burns``) are executed in the same truth run as the in-plane ones, and the
truth's mean LTDN (``analytics.ltdn_plan.truth_ltdn``) is checked against the band: ``ltdn_min_excursion_min``,
``ltdn_max_excursion_min``, ``days_outside_ltdn_band``, ``ltdn_within_band``, the inclination, the truth's
argument of latitude at each node burn, and ``summary["ltdn_series"]``. The strategy's own truth run is reused
only when it executed exactly these burns, out-of-plane ones included (``_same_burns``)."""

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
LTDN_CURVE_POINTS = 300  # the LTDN and inclination curves are smooth over the horizon


def _curve(t_s: np.ndarray, d_m: np.ndarray) -> dict[str, list[float]]:
    n = int(t_s.size)
    keep = np.unique(np.round(np.linspace(0, n - 1, min(n, MAX_CURVE_POINTS))).astype(int)) if n else np.arange(0)
    ok = [int(k) for k in keep if math.isfinite(float(d_m[k])) and math.isfinite(float(t_s[k]))]
    return {"t_days": [float(t_s[k]) / 86400.0 for k in ok], "drift_m": [float(d_m[k]) for k in ok]}


def _same_burns(done: Sequence[Burn], maneuvers: Sequence[Maneuver], u0_rad: float, u_rate: float,
                extra: Sequence[Burn] = ()) -> bool:
    """Whether a truth run executed exactly the burns ``maneuvers`` make and the ``extra`` ones (times and RTN
    ΔV, bit for bit)."""
    from analytics.targeting import maneuver_burns

    want = sorted([*(b for m in maneuvers for b in maneuver_burns(m, u0_rad, u_rate)), *extra], key=lambda b: b.t_s)
    return len(want) == len(done) and all(
        a.t_s == b.t_s and np.array_equal(a.dv_rtn_mps, b.dv_rtn_mps) for a, b in zip(want, done, strict=True))


def open_loop_truth_verifier(req: PlanRequest, outcome: PlanOutcome) -> VerificationOut:
    """The plan's burns executed open loop in the truth (``analytics.targeting.execute``, the one executor):
    D against the band and the mean e against the tolerance around the frozen point; with an LTDN band, the
    out-of-plane burns too and the truth LTDN against its band (the module)."""
    from analytics.ltdn_plan import out_of_plane_burns, truth_ltdn
    from analytics.targeting import execute

    sc = outcome.scenario or build_case(req, with_profile=True)
    if sc.profile is None:
        return VerificationOut(status="not-available", method="open-loop truth",
                               message="no solar profile: the truth atmosphere cannot be driven")
    u0 = float(sc.mean0.u_rad)
    band_min = req.ltdn_band_min
    oop = out_of_plane_burns(outcome.ltdn, sc.ref.a_m) if band_min is not None else []
    run = outcome.truth_run
    if (run is None or not _same_burns(run.burns, outcome.plan.maneuvers, u0, sc.ref.u_dot, oop)
            or (band_min is not None and getattr(run, "raan_rad", None) is None)):
        prop = default_truth(sc.satellite, sc.epoch, sc.profile, sc.ref)
        run = execute(prop, sc.y0, sc.track, u0, outcome.plan.maneuvers, sc.horizon_s, e0_dev=sc.e0_dev,
                      extra_burns=oop)
    in_plane = [b for b in run.burns if not any(b is x for x in run.extra_burns)]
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
        "days_outside_band": out_s / 86400.0, "burns": len(in_plane),
        "total_dv_mps": float(sum(abs(b.dv_rtn_mps[1]) for b in in_plane)),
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
    method = ("open-loop truth (Cowell J2..J6, NRLMSIS 2.1, Sun+Moon): the plan's burns at their listed times, "
              "D and e orbit-averaged; e against the truth's frozen point (models.truth.frozen_point_averaged)")
    if band_min is not None and run.raan_rad is not None and run.i_rad is not None:
        lt = truth_ltdn(t, run.raan_rad, run.i_rad, sc, band_min, run.raan0_avg_rad, run.i0_avg_rad)
        summary.update(lt.summary(LTDN_CURVE_POINTS))
        node_err = [math.degrees(abs((u + 0.5 * math.pi) % math.pi - 0.5 * math.pi)) for u in run.extra_burn_u_rad]
        summary.update({
            "out_of_plane_burns": len(run.extra_burns),
            "out_of_plane_dv_mps": float(sum(float(np.linalg.norm(b.dv_rtn_mps)) for b in run.extra_burns)),
            "node_burn_u_error_deg_max": max(node_err) if node_err else 0.0,
        })
        passed = passed and lt.days_outside == 0.0
        rng = f"{summary['ltdn_min_excursion_min']:+.2f}..{summary['ltdn_max_excursion_min']:+.2f} min"
        msg += (f"; the truth LTDN stays inside its ±{band_min:g} min band ({rng})" if not lt.outside.any() else
                f"; the truth LTDN leaves its ±{band_min:g} min band ({rng}, {lt.days_outside:.2f} days outside, "
                f"first on day {summary['ltdn_first_exit_day']:.1f})")
        msg += f" with {len(run.extra_burns)} out-of-plane node burns"
        method += ("; with the out-of-plane node burns (impulse equivalents, analytics.ltdn_plan) in the same run, the "
                   "mean LTDN from the orbit-averaged node against the mean Sun, checked against ±ltdn_band_min")
    return VerificationOut(
        status="passed" if passed else "failed", method=method,
        summary={**summary, SERIES_KEY: _curve(np.asarray(t), np.asarray(d))}, message=msg)
