"""Fewest maneuvers (planner/greedy.py, bounds.py, milp.py): the window
greedy and its lower bound against Kuga's analytic cycle
(Eqs 11-12), a brute-force search, and the HiGHS integer formulation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.errors import InputError
from models.reference import design_reference
from planner import kuga
from planner.bounds import count_lower_bound, kuga_cover_bound
from planner.greedy import greedy_plan
from planner.milp import milp_plan
from planner.plan import PlanStatus
from planner.prediction import ControlProblem, DdotProfile, DriftState, Margins, PredictionModel

DAY = 86400.0
REF = design_reference(14, 9, 26, 10.5)
C = 7.4e-9  # m/s², CBERS D'' at moderate activity (≈ 64 m/day²)


def _varying(days: float, amp: float = 0.3) -> PredictionModel:
    t = np.arange(0.0, days * DAY + 1.0, 6 * 3600.0)
    return PredictionModel.from_reference(REF, DdotProfile(t, C * (1.0 + amp * np.sin(2 * np.pi * t / (27 * DAY)))))


def _check_band(problem: ControlProblem, burns: list[tuple[float, float]], tol_m: float = 1e-3) -> None:
    t = np.linspace(problem.t0_s, problem.t_end_s, 20001)
    d = problem.model.predict(problem.x0, burns, t).d_m
    assert np.min(d) >= problem.d_min_m - tol_m
    assert np.max(d) <= problem.d_max_m + tol_m


@pytest.mark.parametrize("half_width_m", [100.0, 3900.0])
def test_constant_ddot_count_is_kuga(half_width_m: float) -> None:
    """Constant D'', start just after a right-boundary maneuver (D = D_max, Ḋ = −sqrt(2 D'' W)): burns every
    Kuga Δt (Eq 12) of size 2 δa0 (Eq 11), count = floor(T / Δt); lower bound equal."""
    w = 2 * half_width_m
    horizon = 400 * DAY
    model = PredictionModel.from_reference(REF, DdotProfile.constant(C, horizon))
    law = kuga.optimal(C / model.gain_per_s, w, REF.a_m)  # ȧ = D'' / γ < 0
    x0 = DriftState(0.0, half_width_m, -math.sqrt(2 * C * w), REF.ex, REF.ey)
    problem = ControlProblem(model, x0, -half_width_m, half_width_m, horizon, min_spacing_s=0.0)
    g = greedy_plan(problem)
    expected = math.floor(horizon / law.interval_s)
    assert g.count == expected
    assert np.allclose([b.t_s for b in g.burns], law.interval_s * np.arange(1, expected + 1), rtol=0, atol=60.0)
    assert all(b.delta_a_m == pytest.approx(2 * law.offset_m, rel=1e-5) for b in g.burns[:-1])
    lb = count_lower_bound(problem)
    assert lb.proven and lb.count == expected
    # the analytic interval bound is valid and nearly tight (it rounds each arc's end up to its hourly grid)
    assert expected - 1 <= kuga_cover_bound(problem, g.burns[0].t_s) <= expected
    _check_band(problem, [(b.t_s, b.delta_a_m) for b in g.burns])


def test_lower_bound_relations_varying_ddot() -> None:
    model = _varying(365.0)
    x0 = DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey)
    for half in (100.0, 3900.0):
        p = ControlProblem(model, x0, -half, half, 365 * DAY)
        lb = count_lower_bound(p)
        g = greedy_plan(p)
        assert lb.proven
        assert lb.kuga_cover <= lb.count <= g.count
        _check_band(p, [(b.t_s, b.delta_a_m) for b in g.burns])


def _one_burn_feasible(model: PredictionModel, x0: DriftState, half: float, horizon_s: float) -> bool:
    """Brute force: is there a burn time (10-min grid) and a Δa keeping D in ±half until the horizon? For a
    fixed burn time D(t) = D_free(t) + Δa γ (t − t_b), so the admissible Δa form an interval (exact)."""
    t = np.linspace(0.0, horizon_s, 6001)
    free = model.predict(x0, [], t).d_m
    gamma = model.gain_per_s
    for tb in np.arange(0.0, horizon_s, 600.0):
        after = t > tb
        if np.any(np.abs(free[~after]) > half):
            return False  # the free arc already left the band: later burns cannot help
        ramp = gamma * (t[after] - tb)  # < 0
        lo = np.max((half - free[after]) / ramp)
        hi = np.min((-half - free[after]) / ramp)
        if lo <= hi:
            return True
    return False


def test_brute_force_agrees_with_the_greedy_reach() -> None:
    """The greedy's reach with one burn R_1 (= its second burn time) is where one burn stops being enough:
    brute force finds a one-burn plan for T = R_1 − 0.2 d and none for T = R_1 + 0.2 d."""
    model = _varying(30.0)
    x0 = DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey)
    g = greedy_plan(ControlProblem(model, x0, -100.0, 100.0, 25 * DAY, min_spacing_s=0.0))
    r1 = g.burns[1].t_s
    for horizon, count in ((r1 - 0.2 * DAY, 1), (r1 + 0.2 * DAY, 2)):
        p = ControlProblem(model, x0, -100.0, 100.0, horizon, min_spacing_s=0.0)
        assert count_lower_bound(p).count == count
        assert _one_burn_feasible(model, x0, 100.0, horizon) == (count == 1)


@pytest.mark.parametrize(("days", "half", "step_h"), [(30.0, 100.0, 2.0), (90.0, 3900.0, 6.0)])
def test_milp_confirms_the_greedy_count(days: float, half: float, step_h: float) -> None:
    """HiGHS on a grid (burns at grid times, band tightened by max D'' h²/8, so its optimum is an upper bound
    of the continuous one) without the greedy-derived cuts reaches the greedy's proven count: equality of a
    lower and an upper bound."""
    model = _varying(days + 1)
    p = ControlProblem(model, DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey), -half, half, days * DAY)
    lb = count_lower_bound(p)
    r = milp_plan(p, grid_step_s=step_h * 3600.0, time_limit_s=25.0, window_cuts=False)
    assert r.count is not None and r.status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED)
    assert r.count >= lb.count  # the continuous lower bound holds for the grid plan
    assert r.count == lb.count
    _check_band(p, list(r.burns), tol_m=1e-6)
    spacing = np.diff([b[0] for b in r.burns])
    assert np.all(spacing >= p.min_spacing_s - 1e-6)


def test_milp_with_window_cuts_is_proven_for_a_year() -> None:
    model = _varying(366.0)
    p = ControlProblem(model, DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey), -3900.0, 3900.0, 365 * DAY)
    lb = count_lower_bound(p)
    r = milp_plan(p, grid_step_s=12 * 3600.0, time_limit_s=20.0)
    assert r.status == PlanStatus.OPTIMAL
    assert r.count == lb.count
    assert r.dual_bound is not None and r.dual_bound > lb.count - 0.5  # its wall time: benchmarks/planner.py


def test_windows_make_the_greedy_report_infeasibility() -> None:
    """Burns allowed only in the first 2 days and after day 30: the drift leaves the band in between."""
    model = _varying(40.0)
    p = ControlProblem(model, DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey), -100.0, 100.0, 40 * DAY,
                       windows=((0.0, 2 * DAY), (30 * DAY, 40 * DAY)))
    g = greedy_plan(p)
    assert not g.feasible
    assert g.infeasibility is not None
    assert g.infeasibility.constraint == "burn_windows"
    assert g.infeasibility.unit == "m" and g.infeasibility.shortfall > 100.0
    assert 2 * DAY < g.infeasibility.epoch_s < 30 * DAY
    # the relaxation ignores the windows: its count is still a valid (unachievable here) lower bound
    assert count_lower_bound(p).count >= 5


def test_milp_input_errors() -> None:
    model = _varying(10.0)
    p = ControlProblem(model, DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey), -100.0, 100.0, 10 * DAY)
    with pytest.raises(InputError, match="grid_step_s"):
        milp_plan(p, grid_step_s=1.0)
    with pytest.raises(InputError, match="time_limit_s"):
        milp_plan(p, time_limit_s=0.0)


def test_greedy_burns_before_the_after_burn_reserve_is_used_up() -> None:
    """Hysteresis margins (planner/mpc.py): arcs after a burn keep a 156 m reserve, the current arc 3 m. The
    constrained greedy must burn while D is still ≤ D_max − 156 m (the new arc starts inside its own band);
    it used to burn at D_max − 3 m and declare the schedule infeasible. Reference: the band arithmetic."""
    t = np.arange(0.0, 91 * DAY + 1.0, 6 * 3600.0)
    model = PredictionModel.from_reference(REF, DdotProfile(t, np.full(t.size, C)))
    margins = Margins(sigma_d_m=52.0, n_sigma=3.0, sigma_d0_m=1.0, sigma_d_dot0_mps=0.0)
    p = ControlProblem(model, DriftState(0.0, 3000.0, 0.004, REF.ex, REF.ey), -3900.0, 3900.0, 90 * DAY,
                       margins=margins, min_spacing_s=DAY)
    g = greedy_plan(p)
    assert g.feasible and g.count >= 2
    for b in g.burns:
        assert b.d_m <= 3900.0 - 156.0 + 1e-3
