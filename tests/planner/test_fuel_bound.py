"""The proven minimum-fuel bounds of planner/fuel_bound.py.

1. A constant-D̈ case whose minimum is known in closed form (derivation below): lower ≤ closed form ≤ upper on
   nested grids, the lower bound rising and the gap shrinking as the grid is refined.
2. The lower bound is never above the propellant of a verified ``plan_optimal`` plan on random feasible requests
   (the generator of tests/planner/test_properties.py), with and without an e tolerance.
3. Bad input raises InputError naming the field, the value and the allowed range.

Closed form (D̈ = c > 0 constant, band [−L, L], dḊ/dΔa = γ < 0, Galski Eq 13). Let A(t) be the cumulative signed
Δa of any plan, so Ḋ(t) = Ḋ0 + c (t − t0) − |γ| A(t). Over a final window [T − w, T]:
``D(T) − D(T − w) = ∫ Ḋ = w (Ḋ0 + c H − c w/2) − |γ| ∫ A``, and D stays in the band, so
``|γ| mean_[T−w,T] A ≥ Ḋ0 + c H − c w/2 − 2L/w``. The right side is largest at ``w = 2 sqrt(L/c)``:
``Ḋ0 + c H − sqrt(4 c L)`` — the decay of the drift rate over the horizon, less the largest rate the band lets
the final state keep (a parabola from its vertex at −L to +L arrives at ``sqrt(4 c L)``). The cost is
``V/2a · Σ|Δa_k| ≥ V/2a · max|A| ≥ V/2a · mean A``, so
``ΔV_min ≥ V/(2a) · (Ḋ0 + c H − sqrt(4 c L))/|γ|``. It is attained when the start lies on Kuga's optimal cycle
aligned with T (Kuga Eqs 11-12: burns at +L flipping Ḋ from +sqrt(4cL) to −sqrt(4cL), period 2w): from the vertex
(D0, Ḋ0) = (−L, 0) with H = (2n + 1) w, n burns of |γ| Δa = 2 sqrt(4cL) end at (L, +sqrt(4cL)), and
``n · 2 sqrt(4cL) = c H − sqrt(4cL)``. So there the minimum is exactly
``ΔV* = V/(2a) · 2 n sqrt(4 c L)/|γ|`` and the propellant ``m0 (1 − exp(−ΔV*/(g0 Isp)))`` (rocket equation, exact
for any split into burns).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from models.drift import drift_rate_change_per_delta_a
from models.errors import InputError
from models.reference import design_reference
from models.satellite import preset, propellant_for_dv
from planner.fuel_bound import map_cvxpy_status, propellant_bounds
from planner.nlp import PlanOptions, plan_optimal
from planner.plan import PlanStatus
from tests.planner.test_properties import requests

DAY = 86400.0
REF = design_reference(14, 9, 26, 10.5)  # CBERS-3/4 (DESIGN.md)
SAT = preset("cbers")
C = 7.4e-9  # m/s², CBERS D̈ under moderate activity (tests/planner/test_nlp.py)
VERIFY_TOL_M = 0.5  # planner/nlp.py _VERIFY_TOL_M: a verified plan may exceed the band by this (+1e-4 of the width)


def _closed_form(c: float, half: float, n: int) -> tuple[float, float]:
    """(horizon_s, propellant_kg) of the aligned Kuga-cycle case of the module docstring."""
    gam = abs(drift_rate_change_per_delta_a(REF))
    w = 2.0 * math.sqrt(half / c)
    rate = math.sqrt(4.0 * c * half)
    dv = REF.speed_mps / (2.0 * REF.a_m) * (2 * n * rate) / gam
    return (2 * n + 1) * w, propellant_for_dv(SAT.mass_kg, dv, SAT.isp_s)


@pytest.mark.parametrize(("c", "half", "n"), [(C, 1000.0, 3), (2.5 * C, 100.0, 8)])
def test_constant_ddot_bounds_bracket_the_closed_form_and_the_gap_shrinks(c: float, half: float, n: int) -> None:
    horizon, kg_star = _closed_form(c, half, n)
    t = np.array([0.0, horizon])
    dd = np.array([c, c])
    w_days = 2.0 * math.sqrt(half / c) / DAY
    lows, gaps = [], []
    for step in (w_days / 2.0, w_days / 4.0, w_days / 8.0, w_days / 32.0):  # nested grids
        fb = propellant_bounds(REF, t, dd, -half, 0.0, (-half, half), horizon, satellite=SAT, grid_step_s=step * DAY)
        assert fb.status == PlanStatus.OPTIMAL and fb.upper_status == PlanStatus.OPTIMAL, fb.message
        assert fb.lower_kg is not None and fb.upper_kg is not None and fb.gap_kg is not None
        assert fb.lower_kg <= kg_star <= fb.upper_kg, (step, fb.lower_kg, kg_star, fb.upper_kg)
        assert fb.upper_max_violation_m is not None and fb.upper_max_violation_m < 1e-3
        lows.append(fb.lower_kg)
        gaps.append(fb.gap_kg)
    # nested grids: the lower bound never falls (a fine-grid plan splits onto the coarse grid at equal cost)
    assert all(b >= a * (1.0 - 1e-9) for a, b in zip(lows, lows[1:], strict=False)), lows
    assert all(b < a for a, b in zip(gaps, gaps[1:], strict=False)), gaps
    assert gaps[-1] < 1e-3 * kg_star, gaps  # 1/32 of a half-cycle: the bounds meet to 0.1 %
    # on the grid that holds the optimal burn epochs (w/2 divides (2k+1) w) the lower bound is the closed form
    assert lows[0] == pytest.approx(kg_star, rel=2e-6)


def test_eccentricity_tolerance_raises_the_bound_by_the_correction_cost() -> None:
    """Δe cost V|Δe|/2 (Kuga Eq 53): starting 3e-4 from the frozen point with a 1e-4 tolerance the first burn must
    correct ≥ 2e-4, which costs ≥ V·1e-4 on top of nothing (a short horizon needing a single small Δa)."""
    horizon = 30 * DAY
    t = np.array([0.0, horizon])
    dd = np.full(2, C)
    e0 = (3e-4, REF.ey)
    fb = propellant_bounds(REF, t, dd, 0.0, 0.0, (-1000.0, 1000.0), horizon, satellite=SAT, e0=e0,
                           e_tolerance=1e-4, grid_step_s=DAY / 4)
    assert fb.status == PlanStatus.OPTIMAL and fb.upper_status == PlanStatus.OPTIMAL, fb.message
    assert fb.lower_dv_mps is not None and fb.upper_dv_mps is not None
    need = REF.speed_mps * 2e-4 / 2.0
    assert fb.lower_dv_mps >= need * (1 - 1e-5)
    assert fb.lower_dv_mps <= fb.upper_dv_mps <= 1.01 * fb.lower_dv_mps
    free = propellant_bounds(REF, t, dd, 0.0, 0.0, (-1000.0, 1000.0), horizon, satellite=SAT, e0=e0,
                             grid_step_s=DAY / 4)
    assert free.lower_dv_mps is not None and free.lower_dv_mps < 0.5 * need  # without tolerance e is free


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(req=requests(), e_tol=st.sampled_from([None, 5e-4]))
def test_lower_bound_is_never_above_a_verified_plan(req: dict[str, Any], e_tol: float | None) -> None:
    half = req["half"]
    horizon = req["days"] * DAY
    plan = plan_optimal(REF, req["t"], req["dd"], req["d0"], req["v0"], (-half, half), horizon, SAT,
                        PlanOptions(e_tolerance=e_tol))
    if plan.status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED):
        return  # only verified plans are compared (no budget is passed, so the requests are feasible)
    assert plan.diagnostics["verification"]["band_violation_m"] == 0.0
    # the plan is verified inside the band widened by the check's tolerance: bound that band
    tol = VERIFY_TOL_M + 1e-4 * 2.0 * half
    fb = propellant_bounds(REF, req["t"], req["dd"], req["d0"], req["v0"], (-half - tol, half + tol), horizon,
                           satellite=SAT, e_tolerance=e_tol, grid_step_s=DAY / 4)
    assert fb.status == PlanStatus.OPTIMAL, fb.message
    assert fb.lower_kg is not None
    assert fb.lower_kg <= plan.propellant_kg * (1.0 + 1e-9) + 1e-12, (fb.lower_kg, plan.propellant_kg)
    if fb.upper_kg is not None:
        assert fb.lower_kg <= fb.upper_kg


def test_status_vocabulary() -> None:
    assert map_cvxpy_status("optimal") == PlanStatus.OPTIMAL
    assert map_cvxpy_status("optimal_inaccurate") == PlanStatus.DEGRADED
    assert map_cvxpy_status("infeasible") == PlanStatus.INFEASIBLE
    assert map_cvxpy_status("user_limit") == PlanStatus.LIMIT
    assert map_cvxpy_status(None) == PlanStatus.NUMERICAL
    assert map_cvxpy_status("something else") == PlanStatus.NUMERICAL


def test_start_outside_the_band_is_infeasible_not_an_exception() -> None:
    t = np.array([0.0, 40 * DAY])
    fb = propellant_bounds(REF, t, np.full(2, C), 150.0, 0.0, (-100.0, 100.0), 40 * DAY, satellite=SAT)
    assert fb.status == PlanStatus.INFEASIBLE and fb.lower_kg is None and "outside the band" in fb.message


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"band_m": (100.0, -100.0)}, ["band_m", "allowed range"]),
    ({"band_m": 5.0}, ["band_m", "pair"]),
    ({"horizon_s": -1.0}, ["horizon_s", "allowed range"]),
    ({"horizon_s": 90 * DAY}, ["outside the allowed range", "D'' samples"]),
    ({"grid_step_s": 10.0}, ["grid_step_s", "10.0", "allowed range"]),
    ({"grid_step_s": 50 * DAY}, ["grid_step_s", "allowed range"]),
    ({"e_tolerance": 0.0}, ["e_tolerance", "allowed range"]),
    ({"e_tolerance": 1e-4, "solver": "OSQP"}, ["OSQP", "second-order cone"]),
    ({"solver": "ECOS"}, ["solver", "'ECOS'", "allowed values"]),
    ({"satellite": None}, ["satellite"]),
    ({"e0": (0.2, 0.0)}, ["allowed range"]),
    ({"d0_m": math.nan}, ["d_m", "not finite"]),
    ({"ddot_mps2": [C, math.inf]}, ["ddot_mps2", "not finite"]),
])
def test_bad_input_names_the_field_and_the_range(kwargs: dict[str, Any], words: list[str]) -> None:
    args: dict[str, Any] = {"ref": REF, "t_grid_s": [0.0, 40 * DAY], "ddot_mps2": [C, C], "d0_m": 0.0,
                            "d_dot0_mps": 0.0, "band_m": (-100.0, 100.0), "horizon_s": 40 * DAY, "satellite": SAT}
    args.update(kwargs)
    with pytest.raises(InputError) as err:
        propellant_bounds(**args)
    for word in words:
        assert word in str(err.value), str(err.value)
