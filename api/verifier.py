"""The plan verifier registered with the service: the plan's burns executed open-loop in the truth
simulator (full force model, NRLMSIS drag on the request's profile), D from orbit-averaged elements."""

from __future__ import annotations

from analytics.verify import verify_open_loop
from api.schemas import PlanRequest, VerificationOut
from api.service import PlanOutcome, build_scenario
from models.truth import default_truth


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
        summary=dict(res.summary),
        message="the planned burns keep the truth ground track inside the band" if inside else
        f"the truth ground track leaves the band for {res.summary['time_outside_band_s'] / 86400:.2f} days")
