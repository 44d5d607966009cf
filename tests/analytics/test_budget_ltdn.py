"""Issue 21: fuel budgets report in-plane and out-of-plane propellant separately and together. Outside reference:
Tsiolkovsky's rocket equation - the out-of-plane propellant is m0 (1 - exp(-ΔV / (g0 Isp))) of its ΔV to within
the mass the in-plane burns took first, and the parts add up to the totals."""

from __future__ import annotations

import math

import pytest

from analytics.jobs import budget_job
from analytics.outcome import JobContext
from analytics.registry import default_registry

G0 = 9.80665


def test_period_budget_splits_in_plane_and_out_of_plane() -> None:
    reg = default_registry()
    ctx = JobContext(job_id="t", progress=lambda f, m="": None, strategies=reg.strategies, verifier=None)
    body = {"years": 1.0, "scenario": {"strategy": "kuga", "horizon_days": 365.0, "ltdn_band_min": 2.0,
                                       "rehearsal": {"enabled": False}}}
    out = budget_job({"request": body}, ctx)
    assert out["out_of_plane_count"] >= 1 and out["out_of_plane_dv_mps"] > 0.5  # ±2 min needs a plane change
    assert out["in_plane_count"] + out["out_of_plane_count"] == out["maneuver_count"]
    assert out["in_plane_propellant_kg"] + out["out_of_plane_propellant_kg"] == pytest.approx(
        out["total_propellant_kg"], rel=1e-9)
    m0, isp = out["initial_mass_kg"], 215.0  # the cbers preset's Isp
    rocket = m0 * (1.0 - math.exp(-out["out_of_plane_dv_mps"] / (G0 * isp)))
    assert out["out_of_plane_propellant_kg"] == pytest.approx(rocket, rel=0.01)


def test_monte_carlo_budget_adds_the_missions_out_of_plane_part() -> None:
    # 5 years at ±10 min: one plane change about every law interval (~5 years for CBERS, docs/ltdn.md); the
    # out-of-plane propellant follows the rocket equation of its ΔV (Tsiolkovsky) and adds to the in-plane p50
    from analytics.jobs import mission_out_of_plane
    from analytics.schema import BudgetRequest

    req = BudgetRequest.model_validate({"years": 5.0, "samples": 1, "scenario": {"strategy": "nlp",
                                                                                 "ltdn_band_min": 10.0}})
    oop = mission_out_of_plane(req)
    assert oop["count"] >= 1 and oop["max_excursion_min"] <= 10.0 + 1e-6
    rocket = 1450.0 * (1.0 - math.exp(-oop["dv_mps"] / (G0 * 215.0)))
    assert oop["propellant_kg"] == pytest.approx(rocket, rel=0.01)
