"""Service adapters for the optimal planners (planner/nlp.py, planner/milp.py).

The planner's D-ddot forecast comes from the mean-element model driven by the request's solar
profile (drag at the reference altitude plus the luni-solar inclination term), sampled every 6 h."""

from __future__ import annotations

import numpy as np

from api.schemas import PlanRequest
from api.service import PlanOutcome, build_scenario
from models.errors import InputError
from models.truth import default_truth, mean_element_model
from planner.nlp import PlanOptions, plan_optimal
from planner.prediction import ddot_profile_from_mean_model

DDOT_STEP_S = 6 * 3600.0


def _optimal(req: PlanRequest, strategy: str) -> PlanOutcome:
    sc = build_scenario(req, with_profile=True)
    if sc.profile is None:
        raise InputError("solar_profile: the optimal planners need a solar profile for the D-ddot forecast")
    mp, ini = mean_element_model(default_truth(sc.satellite, sc.epoch, sc.profile, sc.ref), sc.ref)
    grid = np.arange(0.0, sc.horizon_s + 2 * DDOT_STEP_S, DDOT_STEP_S)
    prof = ddot_profile_from_mean_model(mp, ini, grid)
    options = PlanOptions(strategy="milp" if strategy == "milp" else "nlp",
                          propellant_budget_kg=req.fuel_budget_kg, e_tolerance=req.eccentricity_tolerance)
    plan = plan_optimal(sc.ref, prof.t_s, prof.ddot_mps2, sc.drift0_m, 0.0, sc.band_m, sc.horizon_s,
                        satellite=sc.satellite, options=options)
    return PlanOutcome(plan=plan, scenario=sc)


def nlp_strategy(req: PlanRequest) -> PlanOutcome:
    return _optimal(req, "nlp")


def milp_strategy(req: PlanRequest) -> PlanOutcome:
    return _optimal(req, "milp")
