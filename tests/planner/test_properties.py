"""Hypothesis properties of the optimal planner (planner/nlp.py) over random, well-posed requests.

For a request with a dead-band half-width of 100..4000 m, a D'' forecast of 0.5..2 times the CBERS
magnitude with a 27-day solar-rotation ripple (Galski & Orlando sec. 3), an initial D inside the band and
an initial rate that does not leave it before a first burn is possible, ``plan_optimal`` returns

* ``optimal`` or ``degraded`` with its own ``diagnostics["verification"]`` inside the band, confirmed by
  an independent dense evaluation of the numpy prediction (never IPOPT's claim alone), burns inside the
  horizon and at least ``min_spacing_s`` apart; or
* ``infeasible`` with an :class:`~planner.plan.Infeasibility` naming a constraint, an epoch inside the
  horizon, a finite positive shortfall and a message;

and never a NaN or an infinity in any number of the plan (maneuvers, infeasibility, diagnostics,
provenance). Examples are few and horizons short (30-90 days) so the file runs in well under a minute.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from models.reference import design_reference
from models.satellite import preset
from planner.nlp import PlanOptions, plan_optimal
from planner.plan import Plan, PlanStatus
from planner.prediction import DdotProfile, DriftState, PredictionModel

DAY = 86400.0
REF = design_reference(14, 9, 26, 10.5)  # CBERS-3/4: 14 + 9/26 rev/day, LTDN 10:30 (DESIGN.md)
SAT = preset("cbers")
C = 7.4e-9  # m/s^2: CBERS D'' under moderate activity (tests/planner/test_nlp.py)
STEP = 6 * 3600.0  # s, forecast sampling
# Known bug (planner/milp.py, milp_plan): HiGHS's mip_gap is inf when it has no incumbent (an infeasible
# grid MILP) and goes into the diagnostics as float("inf"); the API replaces it with null
# (api/service.py _finite_json) but the library's Plan carries it. Reproduced, strictly, by
# test_milp_infeasible_diagnostics_are_finite below; excluded here so the property keeps checking the rest.
KNOWN_NON_FINITE = {"plan.diagnostics['milp']['mip_gap']"}
CONSTRAINTS = {"deadband", "fuel_budget", "max_dv_per_burn", "e_tolerance", "spacing", "windows", "horizon"}


@st.composite
def requests(draw: st.DrawFn) -> dict[str, Any]:
    half = draw(st.floats(100.0, 4000.0))
    scale = draw(st.floats(0.5, 2.0))
    amp = draw(st.floats(0.0, 0.5))
    phase = draw(st.floats(0.0, 2 * math.pi))
    days = draw(st.integers(30, 90))
    d0 = draw(st.floats(-0.9, 0.9)) * half
    # D'' > 0: from (D0, V0 < 0) the free drift bottoms out at D0 - V0²/(2 D''); keep that inside the band
    c_min = C * scale * (1.0 - amp)
    v_lo = -0.9 * math.sqrt(2.0 * c_min * (d0 + half))
    v_hi = 0.9 * math.sqrt(2.0 * c_min * (half - d0))
    v0 = draw(st.floats(v_lo, v_hi))
    budget = draw(st.one_of(st.none(), st.floats(0.01, 2.0)))  # m/s; some too small: infeasible is fine
    t = np.arange(0.0, (days + 1) * DAY + 1.0, STEP)
    dd = C * scale * (1.0 + amp * np.sin(2 * np.pi * t / (27 * DAY) + phase))
    return {"half": half, "days": days, "d0": d0, "v0": v0, "t": t, "dd": dd, "budget": budget}


def _non_finite(obj: Any, path: str = "plan") -> list[str]:
    """Paths of every float in ``obj`` (dataclasses, dicts, sequences, numpy) that is NaN or infinite."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return [p for f in dataclasses.fields(obj) for p in _non_finite(getattr(obj, f.name), f"{path}.{f.name}")]
    if isinstance(obj, dict):
        return [p for k, v in obj.items() for p in _non_finite(v, f"{path}[{k!r}]")]
    if isinstance(obj, list | tuple):
        return [p for i, v in enumerate(obj) for p in _non_finite(v, f"{path}[{i}]")]
    if isinstance(obj, np.ndarray):
        return [] if obj.dtype.kind not in "fc" or np.all(np.isfinite(obj)) else [path]
    if isinstance(obj, float | np.floating):
        return [] if math.isfinite(float(obj)) else [path]
    return []


def _check(plan: Plan, req: dict[str, Any], options: PlanOptions) -> None:
    half, horizon = req["half"], req["days"] * DAY
    event(f"status {plan.status}" + ("" if plan.infeasibility is None else f" ({plan.infeasibility.constraint})"))
    bad = [p for p in _non_finite(plan) if p not in KNOWN_NON_FINITE]
    assert bad == [], bad
    if plan.status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED):
        ver = plan.diagnostics["verification"]
        tol = 0.5 + 1e-4 * 2 * half  # planner/nlp.py _VERIFY_TOL_M plus 1e-4 of the width
        assert ver["band_violation_m"] == 0.0, ver
        assert -half - tol <= ver["min_drift_m"] <= ver["max_drift_m"] <= half + tol, ver
        epochs = np.array([m.epoch_s for m in plan.maneuvers])
        assert np.all((epochs >= -1.0) & (epochs <= horizon + 1.0)), epochs
        assert np.all(np.diff(epochs) >= options.min_spacing_s - 1.0), epochs
        # independent dense check: the numpy prediction of the planned burns, 20000 points
        model = PredictionModel.from_reference(REF, DdotProfile(req["t"], req["dd"]))
        tt = np.linspace(0.0, horizon, 20001)
        d = model.predict(DriftState(0.0, req["d0"], req["v0"], REF.ex, REF.ey), plan.maneuvers, tt).d_m
        assert float(np.max(d)) <= half + tol and float(np.min(d)) >= -half - tol, (np.min(d), np.max(d))
        if req["budget"] is not None:
            assert plan.total_dv_mps <= req["budget"] * (1 + 1e-6) + 1e-9
    else:
        assert plan.status == PlanStatus.INFEASIBLE, (plan.status, plan.message)
        inf = plan.infeasibility
        assert inf is not None and inf.constraint in CONSTRAINTS, inf
        assert inf.message and math.isfinite(inf.shortfall) and inf.shortfall > 0.0, inf
        assert -1.0 <= inf.epoch_s <= horizon + 1.0, inf


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(req=requests())
def test_nlp_plan_is_verified_inside_the_band_or_infeasible_with_a_reason(req: dict[str, Any]) -> None:
    options = PlanOptions(strategy="nlp", dv_budget_mps=req["budget"])
    plan = plan_optimal(REF, req["t"], req["dd"], req["d0"], req["v0"], (-req["half"], req["half"]),
                        req["days"] * DAY, SAT, options)
    _check(plan, req, options)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(req=requests())
def test_milp_plan_is_verified_inside_the_band_or_infeasible_with_a_reason(req: dict[str, Any]) -> None:
    options = PlanOptions(strategy="milp", dv_budget_mps=req["budget"], milp_time_limit_s=10.0)
    plan = plan_optimal(REF, req["t"], req["dd"], req["d0"], req["v0"], (-req["half"], req["half"]),
                        req["days"] * DAY, SAT, options)
    _check(plan, req, options)


def test_milp_infeasible_diagnostics_are_finite() -> None:
    """A 60-day plan on ±500 m with a 0.01 m/s budget: the grid MILP is infeasible, HiGHS has no incumbent."""
    t = np.arange(0.0, 61 * DAY + 1.0, STEP)
    plan = plan_optimal(REF, t, np.full(t.shape, C), 0.0, 0.0, (-500.0, 500.0), 60 * DAY, SAT,
                        PlanOptions(strategy="milp", dv_budget_mps=0.01))
    assert plan.status == PlanStatus.INFEASIBLE
    assert _non_finite(plan) == []
