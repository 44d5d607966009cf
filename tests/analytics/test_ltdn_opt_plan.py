"""The optimal strategies' out-of-plane maneuvers (planner.ltdn_opt) in a plan: nlp/milp requests take the
program's, kuga keeps the closed-form law's; the plan's out-of-plane ΔV is never below its proven bound
(planner.ltdn_bound) and the summary reports that bound beside the in-plane one; a second phased SSO runs
unchanged.

Outside references: the linear-programming lower bound of planner.ltdn_bound (its splitting proof, docs/ltdn.md §8)
and ΔV = 2V sin(Δi/2) (Vallado Eq 6-23) for the impulsive ΔV it bounds; the band itself, sampled.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from analytics.case import build_case
from analytics.ltdn_plan import ltdn_part
from analytics.outcome import PlanOutcome
from analytics.plan_result import not_verified, present_plan
from analytics.schema import PlanRequest
from planner.ltdn_opt import impulsive_dv_mps
from planner.plan import Plan, PlanStatus

CBERS = {"kind": "repeat", "N": 14, "P": 9, "Q": 26, "ltdn": "10:30"}
SECOND = {"kind": "repeat", "N": 15, "P": 1, "Q": 5, "ltdn": "13:30"}  # tests/analytics/test_any_satellite.py


def _part(strategy: str, reference: dict, years: float, **constraints: object):
    req = PlanRequest.model_validate({
        "horizon_days": years * 365.25, "strategy": strategy, "reference": reference,
        "solar_profile": {"kind": "preset", "name": "moderate"}, "rehearsal": {"enabled": False},
        "ltdn_band_min": 10.0, "constraints": constraints})
    sc = build_case(req, with_profile=False)
    plan = Plan(strategy=strategy, status=PlanStatus.OPTIMAL, horizon_s=sc.horizon_s)
    part = ltdn_part(req, PlanOutcome(plan=plan, scenario=sc), sc)
    return req, sc, plan, part


@pytest.mark.parametrize("reference", [CBERS, SECOND])
def test_optimal_strategies_plan_their_plane_changes_above_the_bound(reference):
    req, sc, plan, part = _part("nlp", reference, 5.0)
    law = part.report.law
    assert law["planner"].startswith("planner.ltdn_opt") and law["program"]["status"] == "optimal"
    bound = law["out_of_plane_bounds"]
    dv = impulsive_dv_mps(part.schedule, sc.ref.a_m)
    assert part.schedule.maneuvers and dv >= bound["lower_dv_mps"]
    assert part.report.inside_band  # the mean-element model's check of the plan's LTDN
    res = present_plan(req, PlanOutcome(plan=plan, scenario=sc, ltdn=part), sc, not_verified("test"))
    s = res.summary
    assert s.out_of_plane_dv_lower_bound_mps == pytest.approx(bound["lower_dv_mps"])
    assert s.out_of_plane_count_lower_bound == bound["min_maneuvers"] <= s.out_of_plane_count
    assert s.out_of_plane_dv_mps >= s.out_of_plane_dv_lower_bound_mps
    _, _, _, kuga = _part("kuga", reference, 5.0)  # the closed-form law spends more over the same horizon
    assert kuga.report.law["planner"].startswith("planner.ltdn_schedule")
    assert impulsive_dv_mps(kuga.schedule, sc.ref.a_m) >= dv


def test_spacing_and_cap_of_the_request_are_kept():
    _, sc, _, part = _part("milp", CBERS, 5.0, out_of_plane_min_spacing_days=400.0, out_of_plane_max_delta_i_deg=0.05)
    ms = part.schedule.maneuvers
    assert len(ms) >= 2  # the cap forces a split of the 5-year total
    assert all(abs(math.degrees(m.delta_i_rad)) <= 0.05 + 1e-9 for m in ms)
    assert np.all(np.diff([m.epoch_s for m in ms]) >= 400 * 86400.0 - 1e-6)
    assert part.report.inside_band
    prog = part.report.law["program"]
    # the program caps the bias change, (1 + ρ) Δi, ρ the tangential compensation's node-rate share (−0.7 %)
    assert prog["min_spacing_days"] == 400.0 and prog["max_delta_i_deg"] == pytest.approx(0.05, rel=0.02)
