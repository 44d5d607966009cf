"""A plan with an LTDN band (issue 21): out-of-plane maneuvers beside the in-plane ones, their own cost in the
summary, the LTDN excursion reported; the same request on a second phased SSO.

Outside references: the rocket equation (Tsiolkovsky) for the propellant booked per maneuver; the law's
interval (docs/ltdn.md, Kuga Eqs 13-20 carried over) for the spacing; the band itself.
"""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from analytics.case import build_case
from analytics.ltdn_plan import ltdn_part
from analytics.outcome import PlanOutcome
from analytics.plan_result import not_verified, present_plan
from analytics.schema import PlanRequest
from models.satellite import propellant_for_dv
from planner.plan import Plan, PlanStatus


def _request(**extra: object) -> PlanRequest:
    body = {"horizon_days": 3 * 365.0, "strategy": "kuga", "solar_profile": {"kind": "preset", "name": "moderate"},
            "rehearsal": {"enabled": False}, "ltdn_band_min": 5.0}
    body.update(extra)
    return PlanRequest.model_validate(body)


def test_ltdn_band_is_off_by_default_and_bounded():
    assert PlanRequest().ltdn_band_min is None
    for bad in (0.0, 121.0, float("nan")):
        with pytest.raises(ValidationError, match="ltdn_band_min"):
            PlanRequest.model_validate({"ltdn_band_min": bad})


@pytest.mark.parametrize("reference", [
    {"kind": "repeat", "N": 14, "P": 9, "Q": 26, "ltdn": "10:30"},  # CBERS
    {"kind": "repeat", "N": 14, "P": 9, "Q": 16, "ltdn": "10:00"},  # a Landsat-like second orbit, same code
])
def test_plan_carries_out_of_plane_maneuvers_with_their_own_cost(reference):
    req = _request(reference=reference)
    sc = build_case(req, with_profile=False)
    outcome = PlanOutcome(plan=Plan(strategy="kuga", status=PlanStatus.OPTIMAL, horizon_s=sc.horizon_s), scenario=sc)
    part = ltdn_part(req, outcome, sc)
    res = present_plan(req, PlanOutcome(plan=outcome.plan, scenario=sc, ltdn=part), sc, not_verified("test"))
    oop = [m for m in res.maneuvers if m.kind == "out-of-plane"]
    assert oop and all(m.burn_pattern == "node-burns" and m.delta_i_deg != 0.0 for m in oop)
    s = res.summary
    assert s.out_of_plane_count == len(oop) and s.in_plane_count == 0
    assert s.out_of_plane_dv_mps == pytest.approx(sum(m.total_dv_mps for m in oop), rel=1e-12)
    assert s.propellant_kg == pytest.approx(s.in_plane_propellant_kg + s.out_of_plane_propellant_kg, rel=1e-12)
    mass = sc.satellite.mass_kg
    for m in oop:  # Tsiolkovsky per burn from the running mass
        for b in m.burns:
            dm = propellant_for_dv(mass, math.sqrt(sum(x * x for x in b.dv_rtn_mps)), sc.satellite.isp_s)
            assert b.propellant_kg == pytest.approx(dm, rel=1e-9)
            mass -= dm
        # ΔV ≈ V Δi (Vallado Eq 6-23, small angle), the tangential part adding almost nothing
        assert m.total_dv_mps == pytest.approx(sc.ref.speed_mps * abs(math.radians(m.delta_i_deg)), rel=0.01)
    lt = res.ltdn
    assert lt is not None and lt.half_band_min == 5.0
    assert lt.inside_band and lt.max_excursion_min <= 5.0 + 1e-6
    assert lt.inclination_rate_deg_per_year < 0  # the Sun lowers a morning SSO's inclination


def test_a_state_outside_the_band_is_corrected_at_once():
    """The on-reference state's node is placed on the *true* Sun (models.truth): on 1 January its mean local time
    is 3.4 min past 10:30 (the equation of time), outside a ±3 min band; the first maneuver is at the epoch and
    brings it back within the recovery time."""
    req = _request(ltdn_band_min=3.0, horizon_days=365.0)
    sc = build_case(req, with_profile=False)
    outcome = PlanOutcome(plan=Plan(strategy="kuga", status=PlanStatus.OPTIMAL, horizon_s=sc.horizon_s), scenario=sc)
    part = ltdn_part(req, outcome, sc)
    assert part.report.initial_offset_min == pytest.approx(3.4, abs=0.1)
    first = part.schedule.maneuvers[0]
    assert first.epoch_s == 0.0 and "beyond" in first.reason
    assert not part.report.inside_band and 0.0 < part.report.days_outside_band <= 31.0
