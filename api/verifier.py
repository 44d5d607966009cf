"""The plan verifier registered with the service: the plan's burns executed open-loop in the truth
simulator (full force model, NRLMSIS drag on the request's profile), D from orbit-averaged elements.

Besides the band figures, the summary carries the truth D(t) itself, thinned to at most
``MAX_CURVE_POINTS`` samples, as ``summary["drift_series"] = {"t_days": [...], "drift_m": [...]}``
(``api.report.SERIES_KEY``): the plan report draws it next to the plan's own D(t)."""

from __future__ import annotations

import math

import numpy as np

from analytics.verify import verify_open_loop
from api.report import SERIES_KEY
from api.schemas import PlanRequest, VerificationOut
from api.service import PlanOutcome, build_scenario
from models.truth import default_truth

MAX_CURVE_POINTS = 1000


def _curve(t_s: np.ndarray, d_m: np.ndarray) -> dict[str, list[float]]:
    n = int(t_s.size)
    keep = np.unique(np.round(np.linspace(0, n - 1, min(n, MAX_CURVE_POINTS))).astype(int)) if n else np.arange(0)
    ok = [int(k) for k in keep if math.isfinite(float(d_m[k])) and math.isfinite(float(t_s[k]))]
    return {"t_days": [float(t_s[k]) / 86400.0 for k in ok], "drift_m": [float(d_m[k]) for k in ok]}


def open_loop_truth_verifier(req: PlanRequest, outcome: PlanOutcome) -> VerificationOut:
    sc = outcome.scenario or build_scenario(req, with_profile=True)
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
