"""The optimal out-of-plane program (planner.ltdn_opt) against closed-form optima and the proven bound.

Outside references: Kuga, Lopes & Rao (ISTS 1996) Eqs 9-12 carried over to the local-time parabola (docs/ltdn.md
§3: the cycle Δt = 4 sqrt(B/(k|i̇|)), the bias δi0 = 2 sqrt(B|i̇|/k)); the single-cycle optimum |i̇|T/2 derived in
docs/ltdn.md §9 (from ℓ(T) ≥ −B and X(s) ≤ Σ|Δi|); brute-force hourly sampling of the parabola for the band; the
linear-programming lower bound of planner.ltdn_bound (its own splitting proof, docs/ltdn.md §8).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.ltdn_bound import out_of_plane_bounds
from planner.ltdn_law import optimal
from planner.ltdn_opt import optimise_bias_changes
from planner.plan import PlanStatus

DAY = 86400.0
YEAR = 365.25 * DAY
# CBERS at 10:30 (docs/ltdn.md §1): i̇ = −0.0314°/yr, ∂Ω̇/∂i = 0.1151 (°/day)/°, k = ∂Ω̇/∂i · 720/π min/s per rad
I_DOT = math.radians(-0.0314) / YEAR
K = 0.1151 / DAY * 720.0 / math.pi
B = 10.0
LAW = optimal(I_DOT, K, B)


def _ell(t_s: np.ndarray, sol, ell0: float, bias0: float, scale: float = 1.0) -> np.ndarray:
    """The parabola with the program's burns, by direct summation (not the solver's matrix)."""
    out = ell0 + K * bias0 * t_s + 0.5 * K * I_DOT * scale * t_s**2
    for tj, xj in zip(sol.t_s, sol.bias_change_rad, strict=True):
        out = out + K * xj * np.clip(t_s - tj, 0.0, None)
    return out


@pytest.mark.parametrize("spacing_days", [0.0, 30.0])
def test_single_cycle_optimum_is_half_the_drift(spacing_days):
    # from the boundary the drift drives towards, no bias, T = 0.8 Δt: one burn of |i̇|T/2 at 0 (docs/ltdn.md §9)
    horizon = 0.8 * LAW.interval_s
    sol = optimise_bias_changes(offset0_min=-B, bias0_rad=0.0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                                half_band_min=B, horizon_s=horizon, grid_step_s=10 * DAY,
                                min_spacing_s=spacing_days * DAY)
    assert sol.status == PlanStatus.OPTIMAL
    assert LAW.interval_s / DAY == pytest.approx(2010.0, rel=0.01)  # the Kuga cycle for these numbers
    assert sol.total_rad == pytest.approx(abs(I_DOT) * horizon / 2.0, rel=1e-6)
    t = np.linspace(0.0, horizon, 20001)
    assert np.all(np.abs(_ell(t, sol, -B, 0.0)) <= B + 1e-6)


def test_two_cycles_cost_three_kuga_biases_and_meet_the_lower_bound():
    # T = 2 Δt: Kuga's cycle twice (δi0 at 0, 2 δi0 at Δt) spends 3 δi0 = |i̇| T − δi0; the program is within 0.1 %
    # of it and the proven lower bound (planner.ltdn_bound) too, so the construction is optimal to that tolerance
    horizon = 2.0 * LAW.interval_s
    sol = optimise_bias_changes(offset0_min=-B, bias0_rad=0.0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                                half_band_min=B, horizon_s=horizon, grid_step_s=5 * DAY)
    kuga = 3.0 * abs(LAW.bias_rad)
    assert sol.total_rad == pytest.approx(kuga, rel=1e-3)
    bound = out_of_plane_bounds(offset0_min=-B, bias0_rad=0.0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                                half_band_min=B, horizon_s=horizon, a_m=7.148865e6, grid_step_s=5 * DAY)
    assert bound.lower_delta_i_rad <= sol.total_rad
    assert bound.lower_delta_i_rad == pytest.approx(kuga, rel=1e-3)
    assert np.min(np.diff(sol.t_s)) >= 30 * DAY - 1e-6


def test_robust_plan_holds_the_band_for_the_whole_drift_interval_with_spacing_and_cap():
    # CBERS from 2001-01-01 (ℓ0 = +3.42 min), 5 years, ξ = 0.1, ≥ 200 days apart, ≤ 0.05° each
    ell0, bias0 = 3.42, -0.6 * abs(LAW.bias_rad)
    cap = math.radians(0.05)
    sol = optimise_bias_changes(offset0_min=ell0, bias0_rad=bias0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                                half_band_min=B, horizon_s=5 * YEAR, xi=0.1, min_spacing_s=200 * DAY,
                                max_delta_i_rad=cap)
    assert sol.status == PlanStatus.OPTIMAL and sol.t_s.size >= 1
    t = np.linspace(0.0, 5 * YEAR, 40001)
    for scale in (0.9, 1.0, 1.1):  # brute force: the band at every hour-ish sample, every drift in the interval
        assert np.all(np.abs(_ell(t, sol, ell0, bias0, scale)) <= B + 1e-6)
    assert np.all(np.abs(sol.bias_change_rad) <= cap * (1 + 1e-7))
    assert np.all(np.diff(sol.t_s) >= 200 * DAY - 1e-6)
    nominal = optimise_bias_changes(offset0_min=ell0, bias0_rad=bias0, i_dot_rad_per_s=I_DOT,
                                    gain_min_per_s_per_rad=K, half_band_min=B, horizon_s=5 * YEAR)
    bound = out_of_plane_bounds(offset0_min=ell0, bias0_rad=bias0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                                half_band_min=B, horizon_s=5 * YEAR, a_m=7.148865e6)
    assert bound.lower_delta_i_rad <= nominal.total_rad <= sol.total_rad  # robustness and constraints cost


def test_a_cap_too_small_is_an_infeasible_result():
    sol = optimise_bias_changes(offset0_min=-B, bias0_rad=0.0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                                half_band_min=B, horizon_s=0.8 * LAW.interval_s, min_spacing_s=1000 * DAY,
                                max_delta_i_rad=math.radians(0.001))
    assert sol.status == PlanStatus.INFEASIBLE and sol.t_s.size == 0
