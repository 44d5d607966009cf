"""The optimal planner (planner/nlp.py) and its receding-horizon controller (planner/mpc.py).

References: Kuga's analytic cycle (Eqs 11-12) for the count and sizes; the proven window-greedy lower bound
(planner/milp.py); the two-burn cost of Kuga Eqs 51/53 (planner/two_burn.py); the rocket equation;
central finite differences of the NLP constraints against CasADi's AD Jacobian; an independent dense
numpy check of every constraint (never IPOPT's claim alone).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from models.errors import InputError
from models.reference import design_reference
from models.satellite import preset, propellant_for_dv
from planner import kuga
from planner.controller import ManeuverCommand, Observation
from planner.greedy import greedy_plan
from planner.mpc import MpcSettings, NlpMpcController
from planner.nlp import (
    PlanOptions,
    SolverCache,
    WarmStart,
    map_ipopt_status,
    plan_optimal,
    solve_problem,
    verify_schedule,
)
from planner.plan import PlanStatus
from planner.prediction import ControlProblem, DdotProfile, DriftState, Margins, PredictionModel
from planner.two_burn import cost_dv_mps

DAY = 86400.0
REF = design_reference(14, 9, 26, 10.5)
SAT = preset("cbers")
C = 7.4e-9


def _samples(days: float, amp: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, days * DAY + 1.0, 6 * 3600.0)
    return t, C * (1.0 + amp * np.sin(2 * np.pi * t / (27 * DAY)))


def _finite_plan(plan) -> None:  # type: ignore[no-untyped-def]
    for m in plan.maneuvers:
        vals = (m.epoch_s, m.delta_a_m, m.delta_ex, m.delta_ey, m.dv1_mps, m.dv2_mps, m.u1_rad, m.u2_rad,
                m.propellant_kg)
        assert all(math.isfinite(v) for v in vals)
    assert math.isfinite(plan.total_dv_mps) and math.isfinite(plan.propellant_kg)


@pytest.mark.parametrize("mu", ["adaptive", "monotone"])  # IPOPT's barrier rule (PlanOptions.mu_strategy)
def test_constant_ddot_plan_meets_the_kuga_count_and_the_minimum_delta_a(mu: str) -> None:
    """Constant D'' from just after a right-boundary maneuver: count == lower bound == floor(T / Δt) (Kuga
    Eq 12); no burn exceeds Kuga's 2 δa0 (Eq 11); and the total Δa reaches its analytic minimum. With
    Ḋ(0) = −sqrt(2 D'' W) and any final state inside the band, Ḋ(T) ≤ +sqrt(2 D'' W), so
    ΣΔa = (Ḋ(0) + D'' T − Ḋ(T)) / |γ| ≥ (D'' T − 2 sqrt(2 D'' W)) / |γ|."""
    w = 200.0
    model = PredictionModel.from_reference(REF, DdotProfile.constant(C, DAY))
    law = kuga.optimal(C / model.gain_per_s, w, REF.a_m)
    horizon = (37 + 0.3) * law.interval_s
    t = np.array([0.0, horizon])
    plan = plan_optimal(REF, t, np.array([C, C]), 100.0, -math.sqrt(2 * C * w), (-100.0, 100.0), horizon, SAT,
                        PlanOptions(min_spacing_s=0.0, mu_strategy=mu))  # type: ignore[arg-type]
    assert plan.status == PlanStatus.OPTIMAL
    assert plan.maneuver_count == plan.count_lower_bound == 37
    assert plan.count_gap == 0
    das = np.array([m.delta_a_m for m in plan.maneuvers])
    assert np.all(das > 0.0) and np.all(das <= 2 * law.offset_m * (1 + 1e-3))
    da_min = (C * horizon - 2 * math.sqrt(2 * C * w)) / abs(model.gain_per_s)
    assert plan.total_delta_a_m >= da_min * (1 - 1e-6)
    assert plan.total_delta_a_m <= da_min * (1 + 5e-3)
    assert plan.total_delta_a_m < plan.diagnostics["greedy"]["total_dv_mps"] * 2 * REF.a_m / REF.speed_mps
    _finite_plan(plan)
    ver = plan.diagnostics["verification"]
    assert ver["band_violation_m"] == 0.0 and -100.5 <= ver["min_drift_m"] and ver["max_drift_m"] <= 100.5


@pytest.mark.parametrize("half", [100.0, 3900.0])
def test_one_year_plan_is_count_optimal_verified_and_cheaper_than_greedy(half: float) -> None:
    t, dd = _samples(366.0)
    plan = plan_optimal(REF, t, dd, 0.0, 0.0, (-half, half), 365 * DAY, SAT)
    assert plan.status == PlanStatus.OPTIMAL
    assert plan.maneuver_count == plan.count_lower_bound
    assert plan.total_dv_mps <= plan.diagnostics["greedy"]["total_dv_mps"] + 1e-9
    _finite_plan(plan)
    # costs: two-burn optimum (Kuga Eqs 51/53) and the rocket equation with decreasing mass
    mass = SAT.mass_kg
    for m in plan.maneuvers:
        assert m.total_dv_mps == pytest.approx(cost_dv_mps(m.delta_a_m, m.delta_ex, m.delta_ey, REF.a_m,
                                                           REF.speed_mps), rel=1e-9)
        assert m.propellant_kg == pytest.approx(propellant_for_dv(mass, m.total_dv_mps, SAT.isp_s), rel=1e-12)
        mass -= m.propellant_kg
    epochs = np.array([m.epoch_s for m in plan.maneuvers])
    assert np.all(np.diff(epochs) >= DAY - 1.0)
    # independent dense check of the band with the numpy prediction
    model = PredictionModel.from_reference(REF, DdotProfile(t, dd))
    tt = np.linspace(0.0, 365 * DAY, 50001)
    d = model.predict(DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey), plan.maneuvers, tt).d_m
    assert np.max(d) <= half + 0.5 and np.min(d) >= -half - 0.5


def test_infeasible_fuel_budget_names_the_budget_and_the_shortfall() -> None:
    t, dd = _samples(121.0)
    base = plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 120 * DAY, SAT)
    assert base.status == PlanStatus.OPTIMAL
    budget = 0.5 * base.total_dv_mps
    plan = plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 120 * DAY, SAT, PlanOptions(dv_budget_mps=budget))
    assert plan.status == PlanStatus.INFEASIBLE
    inf = plan.infeasibility
    assert inf is not None and inf.constraint == "fuel_budget" and inf.unit == "m/s"
    assert inf.shortfall == pytest.approx(base.total_dv_mps - budget, rel=0.02)
    assert 0.0 < inf.epoch_s < 120 * DAY
    assert "m/s" in inf.message
    _finite_plan(plan)
    # the same budget expressed as propellant (rocket equation at the initial mass) gives the same verdict
    prop_kg = SAT.mass_kg * (1 - math.exp(-budget / (9.80665 * SAT.isp_s)))
    plan2 = plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 120 * DAY, SAT,
                         PlanOptions(propellant_budget_kg=prop_kg))
    assert plan2.status == PlanStatus.INFEASIBLE and plan2.infeasibility is not None
    assert plan2.infeasibility.shortfall == pytest.approx(inf.shortfall, rel=1e-3)


def test_windows_blackouts_limits_and_robust_margins() -> None:
    t, dd = _samples(121.0)
    wins = [(k * DAY, k * DAY + 0.5 * DAY) for k in range(120)]  # half of every day
    black = [(40 * DAY, 42 * DAY)]
    opts = PlanOptions(windows=wins, blackouts=black, max_dv_per_burn_mps=0.025,
                       margins=Margins(xi=0.05, epsilon_m=0.5, sigma_d_m=2.0, sigma_d_dot_mps=2e-6))
    plan = plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 120 * DAY, SAT, opts)
    assert plan.status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED)
    assert plan.maneuver_count >= plan.count_lower_bound
    for m in plan.maneuvers:
        frac = (m.epoch_s / DAY) % 1.0
        assert frac <= 0.5 + 1e-6 or frac >= 1.0 - 1e-6
        assert not (40 * DAY < m.epoch_s < 42 * DAY)
        assert m.total_dv_mps <= 0.025 + 1e-9
    ver = plan.diagnostics["verification"]
    assert ver["band_violation_m"] == 0.0 and ver["window_violation_s"] <= 1.0
    nominal = plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 120 * DAY, SAT)
    assert plan.maneuver_count >= nominal.maneuver_count  # margins and windows can only cost burns


def test_eccentricity_tolerance_is_met_after_the_first_burn() -> None:
    t, dd = _samples(121.0)
    ex0 = 2e-4  # |e - e_f| = 2e-4 at the start, tolerance 5e-5
    plan = plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 120 * DAY, SAT, PlanOptions(e_tolerance=5e-5),
                        ex0=ex0, ey0=REF.ey)
    assert plan.status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED)
    model = PredictionModel.from_reference(REF, DdotProfile(t, dd))
    after = [m.epoch_s + 1.0 for m in plan.maneuvers]
    tr = model.predict(DriftState(0.0, 0.0, 0.0, ex0, REF.ey), plan.maneuvers, after)
    assert np.all(np.hypot(tr.ex, tr.ey - REF.ey) <= 5e-5 * (1 + 1e-6))
    first = plan.maneuvers[0]
    assert math.hypot(first.delta_ex, first.delta_ey) >= 1.4e-4  # the correction costs V|Δe|/2 (Eq 53)
    assert first.total_dv_mps == pytest.approx(0.5 * REF.speed_mps * math.hypot(first.delta_ex, first.delta_ey),
                                               rel=1e-6)


def test_milp_strategy_matches_the_bound() -> None:
    t, dd = _samples(121.0)
    plan = plan_optimal(REF, t, dd, 0.0, 0.0, (-3900.0, 3900.0), 120 * DAY, SAT,
                        PlanOptions(strategy="milp", milp_grid_step_s=6 * 3600.0, milp_time_limit_s=20.0))
    assert plan.diagnostics["milp"]["count"] >= plan.count_lower_bound
    assert plan.status == PlanStatus.OPTIMAL
    assert plan.maneuver_count == plan.count_lower_bound


def test_nlp_jacobian_matches_finite_differences() -> None:
    """CasADi's constraint Jacobian of the NLP vs central differences of its constraint function."""
    import planner.nlp as nlp

    t, dd = _samples(31.0)
    model = PredictionModel.from_reference(REF, DdotProfile(t, dd))
    p = ControlProblem(model, DriftState(0.0, 10.0, 1e-4, 3e-5, REF.ey), -100.0, 100.0, 30 * DAY,
                       margins=Margins(xi=0.05, epsilon_m=0.5, sigma_d_m=1.0, sigma_d_dot_mps=1e-6),
                       e_tolerance=1e-4)
    g = greedy_plan(p)
    ws = WarmStart.from_greedy(g)
    built = nlp._build(model, g.count, PlanOptions())
    x0 = nlp._x0_vector(p, built.layout, ws)
    x0 = x0 + 1e-3 * np.random.default_rng(0).standard_normal(x0.size)  # off the warm start
    par = nlp._params(p, built.layout, (1.0, 0.0, 0.0, 0.0, 0.0), 1e-3, 1.0)
    f_g = built.solver.get_function("nlp_g")
    f_j = built.solver.get_function("nlp_jac_g")
    jac = np.asarray(f_j(x0, par)[1].full())
    h = 1e-6
    cols = np.random.default_rng(1).choice(x0.size, 25, replace=False)
    for c in cols:
        e = np.zeros(x0.size)
        e[c] = h
        fd = (np.asarray(f_g(x0 + e, par)).ravel() - np.asarray(f_g(x0 - e, par)).ravel()) / (2 * h)
        assert np.allclose(jac[:, c], fd, rtol=1e-5, atol=1e-6)


def test_nlp_variants_agree_and_large_counts_start_with_the_exact_hessian() -> None:
    """The SX arc functions (uniform grid, fixed tables), the MX ones (parametric tables; a non-uniform grid) and
    the exact Hessian (``hessian='exact'``) plan the same count and ΔV."""
    t, dd = _samples(61.0)
    base = plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 60 * DAY, SAT)
    assert base.status == PlanStatus.OPTIMAL and base.diagnostics["hessian"] == "limited-memory"
    t2 = np.sort(np.append(t, t[10] + 1000.0))  # the same piecewise-linear D'' on a non-uniform grid
    runs = [(t, dd, PlanOptions(fixed_tables=False)), (t, dd, PlanOptions(hessian="exact")),
            (t2, np.interp(t2, t, dd), PlanOptions())]
    for tt, dd_, opts in runs:
        plan = plan_optimal(REF, tt, dd_, 0.0, 0.0, (-100.0, 100.0), 60 * DAY, SAT, opts)
        assert plan.status == PlanStatus.OPTIMAL
        assert plan.maneuver_count == base.maneuver_count == plan.count_lower_bound
        assert plan.total_dv_mps == pytest.approx(base.total_dv_mps, rel=1e-4)
        assert plan.diagnostics["hessian"] == opts.hessian
    with pytest.raises(InputError, match="exact_hessian_min_count"):
        PlanOptions(exact_hessian_min_count=-1)


def test_solar_maximum_plan_at_100_m_converges() -> None:
    """Solar maximum at ±100 m (issue 18: a one-year ``nlp`` plan on CelesTrak 1991 ended ``degraded``, IPOPT
    Maximum_Iterations_Exceeded after 500 exact-Hessian iterations). A D'' like that year's (CelesTrak 1991 through
    the mean-element model: 6e-9 to 7e-8 m/s², mean ~3.5e-8, the 27-day rotation ±45 %) over 120 days, with the
    count threshold of the exact Hessian lowered so this shorter horizon takes the same path as the year: the plan
    converges (Solve_Succeeded, not the last iterate nor the warm start) with the proven minimum count."""
    t = np.arange(0.0, 121 * DAY + 1.0, 6 * 3600.0)
    dd = 3.5e-8 * (1.0 + 0.45 * np.sin(2 * np.pi * t / (27 * DAY)) + 0.2 * np.sin(2 * np.pi * t / (200 * DAY)))
    plan = plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 120 * DAY, SAT,
                        PlanOptions(e_tolerance=2e-4, exact_hessian_min_count=40))
    assert plan.maneuver_count >= 40  # the threshold applies: a large count
    assert plan.status == PlanStatus.OPTIMAL, plan.message
    assert plan.diagnostics["ipopt"]["return_status"] == "Solve_Succeeded"
    assert "fallback" not in plan.diagnostics
    assert plan.maneuver_count == plan.count_lower_bound


def test_status_vocabulary_and_input_errors() -> None:
    assert map_ipopt_status("Solve_Succeeded") == PlanStatus.OPTIMAL
    assert map_ipopt_status("Solved_To_Acceptable_Level") == PlanStatus.DEGRADED
    assert map_ipopt_status("Infeasible_Problem_Detected") == PlanStatus.INFEASIBLE
    assert map_ipopt_status("Maximum_Iterations_Exceeded") == PlanStatus.LIMIT
    assert map_ipopt_status("Restoration_Failed") == PlanStatus.NUMERICAL
    assert map_ipopt_status("Invalid_Option") == PlanStatus.INVALID_INPUT
    assert map_ipopt_status("something new") == PlanStatus.NUMERICAL
    t, dd = _samples(11.0)
    with pytest.raises(InputError, match="d_m"):
        plan_optimal(REF, t, dd, float("nan"), 0.0, (-100.0, 100.0), 10 * DAY, SAT)
    with pytest.raises(InputError, match="deadband"):
        plan_optimal(REF, t, dd, 0.0, 0.0, (100.0, -100.0), 10 * DAY, SAT)
    with pytest.raises(InputError, match="horizon"):
        plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 20 * DAY, SAT)
    with pytest.raises(InputError, match="strategy"):
        PlanOptions(strategy="magic")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="propellant_budget_kg"):
        plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 10 * DAY, SAT, PlanOptions(propellant_budget_kg=2000.0))
    # an initial state outside the band is an infeasible result, not an exception
    plan = plan_optimal(REF, t, dd, 150.0, 0.0, (-100.0, 100.0), 10 * DAY, SAT)
    assert plan.status == PlanStatus.INFEASIBLE and plan.infeasibility is not None
    assert plan.infeasibility.constraint == "deadband" and plan.infeasibility.shortfall == pytest.approx(50.0)


def test_verify_schedule_catches_a_violation() -> None:
    """The independent check can fail: a plan with one burn removed leaves the band."""
    t, dd = _samples(61.0)
    plan = plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 60 * DAY, SAT)
    model = PredictionModel.from_reference(REF, DdotProfile(t, dd))
    p = ControlProblem(model, DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey), -100.0, 100.0, 60 * DAY)
    ms = plan.maneuvers[:3] + plan.maneuvers[4:]
    v = verify_schedule(p, [m.epoch_s for m in ms], [m.delta_a_m for m in ms], [m.delta_ex for m in ms],
                        [m.delta_ey for m in ms])
    assert not v.ok and v.band_violation_m > 10.0


def test_mpc_keeps_the_band_on_the_prediction_plant() -> None:
    """Receding horizon on a plant that is the prediction model with a 5 % D'' error, noisy D observations
    (20 m, plus a 150 m 2u ripple): the band holds and one 90-day solve stays well under a second."""
    t = np.arange(0.0, 160 * DAY + 1.0, 3 * 3600.0)
    dd = C * (1.0 + 0.3 * np.sin(2 * np.pi * t / (27 * DAY)))
    forecast = DdotProfile(t, dd)
    plant = PredictionModel.from_reference(REF, DdotProfile(t, 1.05 * dd))
    ctl = NlpMpcController(MpcSettings(-100.0, 100.0, xi=0.1, replan_interval_s=12 * 3600.0), REF, forecast)
    rng = np.random.default_rng(5)
    x0 = DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey)
    burns: list[tuple[float, float, float, float]] = []
    times = np.arange(0.0, 40 * DAY, 180.0)
    dmin, dmax = math.inf, -math.inf
    for tk in times:
        tr = plant.predict(x0, burns, [tk])
        d = float(tr.d_m[0])
        dmin, dmax = min(dmin, d), max(dmax, d)
        u = (REF.u_dot * tk) % (2 * math.pi)
        obs = Observation(float(tk), d + 150.0 * math.sin(2 * u) + rng.normal(0.0, 20.0), 20.0, REF.a_m,
                          float(tr.ex[0]), float(tr.ey[0]), u)
        cmd = ctl.observe(obs)
        if cmd is not None:
            burns.append((float(tk), cmd.delta_a_m, cmd.delta_ex, cmd.delta_ey))
            ctl.notify_executed(cmd, float(tk))
    assert -100.0 <= dmin and dmax <= 100.0
    assert 5 <= len(burns) <= 12  # optimum ≈ 40 d / 5.4 d ≈ 7
    assert np.all(np.diff([b[0] for b in burns]) >= DAY - 1.0)
    # the re-plan's speed is measured in benchmarks/planner.py (planner_speed.md), not asserted here


def test_negative_ddot_segments_are_handled_and_flagged() -> None:
    """Luni-solar terms can make D'' < 0 at low activity: arcs are then not convex, the NLP bounds them at
    interior samples (with the bulge bound), the independent check still passes and the bound is unproven."""
    t = np.arange(0.0, 61 * DAY + 1.0, 6 * 3600.0)
    dd = C * (0.4 + 0.8 * np.sin(2 * np.pi * t / (14 * DAY)))  # negative for part of every 14 days
    plan = plan_optimal(REF, t, dd, 0.0, 0.0, (-100.0, 100.0), 60 * DAY, SAT)
    assert plan.status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED)
    assert plan.diagnostics["lower_bound"]["proven"] is False
    assert plan.maneuver_count >= plan.count_lower_bound
    assert plan.diagnostics["verification"]["band_violation_m"] == 0.0
    model = PredictionModel.from_reference(REF, DdotProfile(t, dd))
    d = model.predict(DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey), plan.maneuvers, np.linspace(0, 60 * DAY, 30001)).d_m
    assert np.max(np.abs(d)) <= 100.0 + 0.6


def test_mpc_learns_the_drift_gain_from_its_own_burns() -> None:
    """A plant whose dḊ/dΔa is 3 % above the prior (Galski Eq 13): the receding-horizon controller measures
    each executed burn's Ḋ jump from its own noisy fits and ends within 1 % of the plant's gain (a third of
    the prior's error); the band still holds. The reference is the plant's gain, set independently here."""
    t = np.arange(0.0, 120 * DAY + 1.0, 3 * 3600.0)
    forecast = DdotProfile(t, np.full(t.size, C))
    prior = PredictionModel.from_reference(REF, forecast)
    plant = replace(prior, gain_per_s=1.03 * prior.gain_per_s)
    ctl = NlpMpcController(MpcSettings(-1000.0, 1000.0, replan_interval_s=12 * 3600.0), REF, forecast)
    rng = np.random.default_rng(7)
    x0 = DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey)
    burns: list[tuple[float, float, float, float]] = []
    dmin, dmax = math.inf, -math.inf
    for tk in np.arange(0.0, 90 * DAY, 300.0):
        tr = plant.predict(x0, burns, [tk])
        d = float(tr.d_m[0])
        dmin, dmax = min(dmin, d), max(dmax, d)
        u = (REF.u_dot * tk) % (2 * math.pi)
        obs = Observation(float(tk), d + rng.normal(0.0, 20.0), 20.0, REF.a_m, float(tr.ex[0]), float(tr.ey[0]), u)
        cmd = ctl.observe(obs)
        if cmd is not None:
            burns.append((float(tk), cmd.delta_a_m, cmd.delta_ex, cmd.delta_ey))
            ctl.notify_executed(cmd, float(tk))
    assert len(ctl.gain_samples) >= 3
    assert abs(ctl.gain_per_s / plant.gain_per_s - 1.0) < 0.01
    assert ctl.decisions[-1].gain_per_s == ctl.gain_per_s
    assert -1000.0 <= dmin and dmax <= 1000.0


def _mpc_on_plant(settings: MpcSettings, forecast: DdotProfile, plant: PredictionModel, days: float,
                  sigma_m: float, seed: int, delay_s: float = 0.0
                  ) -> tuple[NlpMpcController, list[float], tuple[float, float], list[tuple[float, ...]]]:
    """Run the controller against ``plant`` with noisy observations every 300 s, each command executed
    ``delay_s`` after it is issued. Returns the controller, Ḋ̂ − plant Ḋ at every decision (m/day), the
    plant's (smallest, largest) D (m) and the executed burns (epoch, Δa, Δe_x, Δe_y)."""
    ctl = NlpMpcController(settings, REF, forecast)
    rng = np.random.default_rng(seed)
    x0 = DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey)
    burns: list[tuple[float, float, float, float]] = []
    errors: list[float] = []
    pending: tuple[float, ManeuverCommand] | None = None
    d_min, d_max = math.inf, -math.inf
    for tk in np.arange(0.0, days * DAY, 300.0):
        if pending is not None and tk >= pending[0]:
            t_exec, cmd = pending
            burns.append((t_exec, cmd.delta_a_m, cmd.delta_ex, cmd.delta_ey))
            ctl.notify_executed(cmd, t_exec)
            pending = None
        n_dec = len(ctl.decisions)
        tr = plant.predict(x0, burns, [tk])
        d_min, d_max = min(d_min, float(tr.d_m[0])), max(d_max, float(tr.d_m[0]))
        u = (REF.u_dot * tk) % (2 * math.pi)
        obs = Observation(float(tk), float(tr.d_m[0]) + rng.normal(0.0, sigma_m), sigma_m, REF.a_m,
                          float(tr.ex[0]), float(tr.ey[0]), u)
        cmd = ctl.observe(obs)
        if len(ctl.decisions) > n_dec:
            errors.append((ctl.decisions[-1].d_dot_hat_mps - float(tr.d_dot_mps[0])) * DAY)
        if cmd is not None and pending is None:
            if delay_s == 0.0:
                burns.append((float(tk), cmd.delta_a_m, cmd.delta_ex, cmd.delta_ey))
                ctl.notify_executed(cmd, float(tk))
            else:
                pending = (float(tk) + delay_s, cmd)
    return ctl, errors, (d_min, d_max), burns


def test_mpc_fit_estimates_the_forecast_ddot_offset() -> None:
    """The plant's D'' is 8 % above the forecast (the size of the drag-only forecast's error against the
    truth, planner/mpc.py). Fitting the offset brings the 2-day fit's Ḋ error from the bias a constant
    wrong D'' leaves (~ΔD'' W/2 ≈ 3 m/day here) to well under it, and the fitted offset is near the plant's."""
    t = np.arange(0.0, 40 * DAY + 1.0, 3 * 3600.0)
    forecast = DdotProfile(t, np.full(t.size, C))
    plant = PredictionModel.from_reference(REF, DdotProfile(t, np.full(t.size, 1.08 * C)))
    rms = {}
    for sig in (0.0, 0.1):
        st = MpcSettings(-3000.0, 3000.0, replan_interval_s=12 * 3600.0, ddot_offset_sigma=sig,
                         learn_ddot_ratio=False)
        ctl, err, _, _ = _mpc_on_plant(st, forecast, plant, 16.0, 2.0, 11)
        late = err[len(err) // 3:]
        rms[sig] = float(np.sqrt(np.mean(np.square(late))))
        if sig > 0.0:
            offsets = np.array([d.ddot_offset_mps2 for d in ctl.decisions[len(ctl.decisions) // 3:]])
            assert abs(float(np.median(offsets)) / (0.08 * C) - 1.0) < 0.3
    assert rms[0.0] > 1.5  # m/day: the bias without the offset
    assert rms[0.1] < 0.5 * rms[0.0]


def test_mpc_learns_the_ratio_of_observed_to_forecast_ddot() -> None:
    """The plant's D'' is 25 % above the forecast (about what a forecast F10.7 20 % low does to the drag D'' at
    moderate activity) and oscillates with the forecast's 27-day phase. From its own fits (Ḋ̂ increments along
    each arc against the forecast's ∫D'') the controller learns the ratio to within 3 % of the plant's 1.25, and
    its Ḋ̂ error falls well under the bias the wrong curvature leaves in a 2-day fit without learning (~ΔD'' W/2,
    the reference value of test_mpc_fit_estimates_the_forecast_ddot_offset)."""
    t = np.arange(0.0, 40 * DAY + 1.0, 3 * 3600.0)
    dd = C * (1.0 + 0.3 * np.sin(2 * np.pi * t / (27 * DAY)))
    forecast = DdotProfile(t, dd)
    plant = PredictionModel.from_reference(REF, DdotProfile(t, 1.25 * dd))
    rms = {}
    for learn in (False, True):
        # the ratio alone (no error harmonic: 8 days are too short to tell a constant error from a 27-day one)
        st = MpcSettings(-3000.0, 3000.0, replan_interval_s=12 * 3600.0, learn_ddot_ratio=learn, bias_period_s=None)
        ctl, err, (d_min, d_max), _ = _mpc_on_plant(st, forecast, plant, 8.0, 2.0, 11)
        late = err[len(err) // 2:]
        rms[learn] = float(np.sqrt(np.mean(np.square(late))))
        if learn:
            assert len(ctl.ratio_samples) >= 4
            assert abs(ctl.ddot_ratio / 1.25 - 1.0) < 0.03
            assert ctl.decisions[-1].ddot_ratio == pytest.approx(ctl.ddot_ratio, rel=0.02)
        else:
            assert ctl.ddot_ratio == 1.0 and not ctl.ratio_samples
        assert -3000.0 <= d_min and d_max <= 3000.0
    assert rms[False] > 3.0  # m/day: the bias without learning (measured 16.5 m/day; with learning 0.6 m/day)
    assert rms[True] < 0.3 * rms[False]
    with pytest.raises(InputError, match="ratio_bounds"):
        MpcSettings(-100.0, 100.0, ratio_bounds=(1.1, 2.0))


def test_mpc_uses_the_error_harmonic_only_where_the_data_show_one() -> None:
    """The 27-day error harmonic of the D'' forecast (MpcSettings.bias_period_s) is used only once its amplitude is
    significant (χ² of 2 dof past HARMONIC_CHI2). References: the plants. A
    forecast whose 27-day oscillation is 9 days out of phase with the plant's (amplitude 2 × 0.3 sin(π/3) ≈ 0.52 of
    the mean D'') gets a harmonic; a perfect forecast with 20 m noise gets none (before the gate, the harmonic fitted
    to the samples' scatter cost 7 burns a year at moderate ±100 m: 73 -> 66)."""
    t = np.arange(0.0, 60 * DAY + 1.0, 3 * 3600.0)
    osc = lambda shift_d: C * (1.0 + 0.3 * np.sin(2 * np.pi * (t - shift_d * DAY) / (27 * DAY)))  # noqa: E731
    st = MpcSettings(-3000.0, 3000.0, replan_interval_s=12 * 3600.0)  # the default 27-day harmonic
    amp = {}
    for shift in (0.0, 9.0):
        plant = PredictionModel.from_reference(REF, DdotProfile(t, osc(0.0)))
        ctl, _, _, _ = _mpc_on_plant(st, DdotProfile(t, osc(shift)), plant, 30.0, 20.0, 3)
        amp[shift] = float(np.hypot(*ctl.bias_theta[1:]))
    assert amp[0.0] < 1e-6, amp  # pinned (6e-3 when fitted to the scatter)
    assert 0.2 < amp[9.0] < 1.0, amp  # the plant's error harmonic relative to the forecast's mean D'': ~0.52


def test_solver_cache_never_reuses_a_structure_built_for_other_constants() -> None:
    """The NLP embeds D'' values (fixed tables) and γ as constants: a cached structure from one forecast or
    gain must not answer a problem with another on the same grid. Reference: the same problem solved with a
    fresh cache; the identical problem is a cache hit."""
    t = np.arange(0.0, 200 * DAY + 1.0, 6 * 3600.0)
    base = PredictionModel.from_reference(REF, DdotProfile(t, np.full(t.size, C)))
    x0 = DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey)
    opts = PlanOptions(n_starts=1)
    cache = SolverCache()
    p1 = ControlProblem(base, x0, -1000.0, 1000.0, 180 * DAY)
    first = solve_problem(p1, opts, cache)
    again = solve_problem(p1, opts, cache)
    assert cache.hits >= 1 and again.maneuvers == first.maneuvers
    for model in (replace(base, ddot=DdotProfile(t, np.full(t.size, 1.04 * C))),
                  replace(base, gain_per_s=1.04 * base.gain_per_s)):
        p2 = ControlProblem(model, x0, -1000.0, 1000.0, 180 * DAY)
        cached, fresh = solve_problem(p2, opts, cache), solve_problem(p2, opts, SolverCache())
        assert cached.maneuver_count == fresh.maneuver_count == first.maneuver_count
        assert cached.total_dv_mps == pytest.approx(fresh.total_dv_mps, rel=1e-9)
        assert cached.total_dv_mps != pytest.approx(first.total_dv_mps, rel=1e-4)


def test_lower_reserve_raises_only_the_bottom_of_arcs_after_burns() -> None:
    """``Margins.lower_reserve_m`` (the MPC's hysteresis): every arc after a burn keeps its lowest point
    R above D_min, the first arc (from the current state) may still use the whole band, and the tops are
    not lowered. Reference: the model's own numeric prediction of the planned schedule, sampled densely."""
    t = np.arange(0.0, 200 * DAY + 1.0, 6 * 3600.0)
    model = PredictionModel.from_reference(REF, DdotProfile(t, np.full(t.size, C)))
    x0 = DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey)
    res = {}
    for r in (0.0, 30.0):
        p = ControlProblem(model, x0, -100.0, 100.0, 180 * DAY, margins=Margins(lower_reserve_m=r))
        plan = solve_problem(p, PlanOptions(n_starts=1))
        assert plan.status == PlanStatus.OPTIMAL
        ep = [m.epoch_s for m in plan.maneuvers]
        ts = np.linspace(0.0, 180 * DAY, 40001)
        d = model.predict(x0, plan.maneuvers, ts).d_m
        after = ts > ep[0] + 1.0
        res[r] = (plan.maneuver_count, float(np.min(d[after])), float(np.max(d)), float(np.min(d[~after])))
    assert res[0.0][1] == pytest.approx(-100.0, abs=0.5)
    assert res[30.0][1] >= -70.0 - 0.5 and res[30.0][1] == pytest.approx(-70.0, abs=2.0)
    assert res[30.0][2] == pytest.approx(100.0, abs=0.5)  # tops unchanged
    assert res[30.0][0] > res[0.0][0]  # a narrower band for the arcs: more burns
    bad = ControlProblem(model, x0, -100.0, 100.0, 180 * DAY, margins=Margins(lower_reserve_m=30.0))
    unreserved = solve_problem(replace(bad, margins=Margins()), PlanOptions(n_starts=1))
    v = verify_schedule(bad, [m.epoch_s for m in unreserved.maneuvers], [m.delta_a_m for m in unreserved.maneuvers],
                        [m.delta_ex for m in unreserved.maneuvers], [m.delta_ey for m in unreserved.maneuvers])
    assert not v.ok and v.band_violation_m == pytest.approx(30.0, abs=1.0)


def test_lower_reserve_with_a_descending_first_arc_burns_before_the_reserve_is_used() -> None:
    """The current arc is heading for D_min: with a 30 m reserve the bottom burn must come while D is still
    above D_min + 30 m (the new arc's lower offset), not at D_min (a tangent 'from below' needs an absurd
    Ḋ⁺). Reference: the stricter band [D_min + 30, D_max] without reserve, solved independently, and the
    model's prediction of the planned schedule."""
    t = np.arange(0.0, 80 * DAY + 1.0, 6 * 3600.0)
    model = PredictionModel.from_reference(REF, DdotProfile(t, np.full(t.size, C)))
    v0 = -math.sqrt(2 * C * 150.0)
    x0 = DriftState(0.0, 0.0, v0, REF.ex, REF.ey)
    t70 = (-v0 - math.sqrt(v0 * v0 - 2 * C * 70.0)) / C  # when the free arc reaches D = -70 m
    p = ControlProblem(model, x0, -100.0, 100.0, 40 * DAY, margins=Margins(lower_reserve_m=30.0),
                       earliest_burn_s=0.97 * t70)
    plan = solve_problem(p, PlanOptions(n_starts=1))
    strict = solve_problem(ControlProblem(model, x0, -70.0, 100.0, 40 * DAY, earliest_burn_s=0.97 * t70),
                           PlanOptions(n_starts=1))
    assert plan.status == PlanStatus.OPTIMAL
    assert plan.maneuver_count == strict.maneuver_count
    assert max(abs(m.delta_a_m) for m in plan.maneuvers) < 100.0  # no runaway bottom burn
    d = model.predict(x0, plan.maneuvers, np.linspace(0.0, 40 * DAY, 20001)).d_m
    assert float(np.min(d)) >= -70.0 - 0.5 and float(np.max(d)) <= 100.0 + 0.5


def test_mpc_top_holds_a_late_burn_when_ddot_fell_during_the_arc() -> None:
    """The top of the band is lowered by the drift during ``execution_latency_s``. Near the top of an arc
    whose D'' fell from 4C to C after its apex, the track rises faster than a full arc at the D'' of the next
    days, sqrt(2 C W), so the rise rate used is the current Ḋ when that is larger. Here every burn is executed
    5400 s after its command (within the 6000 s latency, less one 300 s observation step): the plant's D must
    stay inside the band. Reference: the plant's own prediction, sampled every 300 s. Measured: max D
    998.1 m; with the rise rate from D'' alone (the Ḋ term removed from planner/mpc.py) 1006.6 m, which
    fails. The forecast is the plant's, so the D'' ratio learning is off to isolate the top's mechanism (with it
    on: 1000.02 m, two ratio samples whose fits straddle the D'' step, sampled 6-hourly by the controller, come
    out 8-12 % high and move the ratio to 1.003)."""
    t = np.arange(0.0, 200 * DAY + 1.0, 3 * 3600.0)
    prof = DdotProfile(t, np.where(t < 9 * DAY, 4.0 * C, C))
    plant = PredictionModel.from_reference(REF, prof)
    st = MpcSettings(-1000.0, 1000.0, execution_latency_s=6000.0, learn_ddot_ratio=False)
    _, _, (_, d_max), burns = _mpc_on_plant(st, prof, plant, 30.0, 2.0, 3, delay_s=5400.0)
    assert len(burns) >= 2  # the second arc is the one whose D'' fell
    assert d_max <= 1000.0, d_max


def test_mpc_sizes_the_last_burn_for_the_mission_end() -> None:
    """With ``mission_end_s`` the plan ends there with a free terminal state (the band held a slack past it, by
    default the time to rise by the hysteresis reserve at the top): the last burn only keeps D inside the band
    until the end instead of buying a full arc, and no small burn follows it just before the end. Plant: constant
    D'' = C, band ±1000 m, the track at the top ~6 days in, the mission ending at 28 days. Reference: brute force over
    the second burn's epoch (600 s grid) with the first as executed; for a constant-D'' arc
    D = D_b + Ḋ⁺τ + Cτ²/2 the largest Ḋ⁺ keeping D ≤ top until the end + slack (length L) is
    (top − D_b − CL²/2)/L, admissible when the apex stays above the bottom; Δa = (Ḋ⁻ − Ḋ⁺)/|γ| (γ: Galski
    Eq 13). The band is the controller's: top lowered by the latency's drift at sqrt(2 C W), bottom raised by
    the 2.5 % reserve. Measured: 36.42 m at 17.00 d against 36.39 m at 16.99 d (35.23 m on the bare ±1000 m);
    the receding horizon's second burn is 98.3 m, the full arc's. Without dropping the slack in the final arc
    (planner/mpc.py) a third burn of 0.7 m came 5 h before the end."""
    t = np.arange(0.0, 60 * DAY + 1.0, 3 * 3600.0)
    prof = DdotProfile(t, np.full(t.size, C))
    plant = PredictionModel.from_reference(REF, prof)
    x0 = DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey)
    end = 28 * DAY
    st = MpcSettings(-1000.0, 1000.0, mission_end_s=end)
    _, _, (lo, hi), burns = _mpc_on_plant(st, prof, plant, 28.0, 2.0, 5)
    _, _, _, receding = _mpc_on_plant(replace(st, mission_end_s=None), prof, plant, 28.0, 2.0, 5)
    assert len(burns) == len(receding) == 2  # no extra burn at the end
    assert lo >= -1000.0 and hi <= 1000.0, (lo, hi)
    rise = math.sqrt(2.0 * C * 2000.0)
    slack = st.hysteresis_fraction * 2000.0 / rise  # default: the time to rise by the reserve at the top
    top = 1000.0 - rise * st.execution_latency_s
    bottom = -1000.0 + st.hysteresis_fraction * 2000.0
    best = (math.inf, math.nan)
    for t2 in np.arange(burns[0][0] + st.min_spacing_s, end, 600.0):
        s = plant.predict(x0, burns[:1], [t2])
        d_b, v_b = float(s.d_m[0]), float(s.d_dot_mps[0])
        span = end + slack - t2
        v_plus = (top - d_b - C * span * span / 2.0) / span
        if v_plus < 0.0 and -v_plus / C <= span and d_b - v_plus * v_plus / (2.0 * C) < bottom:
            continue  # the arc would dip below the bottom
        best = min(best, ((v_b - v_plus) / abs(plant.gain_per_s), t2))
    assert abs(burns[1][1] / best[0] - 1.0) < 0.02, (burns[1], best)
    assert abs(burns[1][0] - best[1]) < 0.5 * DAY
    assert receding[1][1] > 2.0 * burns[1][1]  # the receding horizon buys the full arc
    for bad in (0.0, math.nan, True):
        with pytest.raises(InputError, match=r"settings\.mission_end_s = .* outside the allowed range"):
            MpcSettings(-1000.0, 1000.0, mission_end_s=bad)


def test_arcs_moved_onto_negative_ddot_are_reclassified_and_solved_again() -> None:
    """The NLP bounds each arc by the kind its warm start gave it (a convex arc by its interior minimum, an arc
    with D'' < 0 by samples). Burns that move a D'' < 0 stretch into an arc bounded as convex can leave the band
    between its stationary points (seen on the 5-year ±100 m plan: 1.7 m below D_min). Here the warm start is the
    greedy's schedule with its sampled arcs mislabelled convex; the first solve fails the independent check, the
    re-classified solution is solved again and holds the band. Reference: the numpy prediction of the returned
    schedule on a 60 s grid (brute force)."""
    t = np.arange(0.0, 80 * DAY + 1.0, 6 * 3600.0)
    prof = DdotProfile(t, C * (1.0 + 1.6 * np.sin(2 * np.pi * t / (9 * DAY))))  # D'' < 0 for ~1/3 of each 9 days
    model = PredictionModel.from_reference(REF, prof)
    p = ControlProblem(model, DriftState(0.0, 0.0, -math.sqrt(2 * C * 100.0), REF.ex, REF.ey), -100.0, 100.0,
                       60 * DAY)
    ws = WarmStart.from_greedy(greedy_plan(p))
    assert "sampled" in ws.arc_kinds
    ends = (*ws.epochs_s, p.t_end_s)
    starts = (0.0, *ws.epochs_s)
    wrong = replace(ws, arc_kinds=tuple("interior" if k == "sampled" else k for k in ws.arc_kinds),
                    arc_min_s=tuple(0.5 * (a + b) if k == "sampled" else m
                                    for k, m, a, b in zip(ws.arc_kinds, ws.arc_min_s, starts, ends, strict=True)),
                    source="mislabelled")
    plan = solve_problem(p, PlanOptions(n_starts=1), warm_start=wrong)
    tried = plan.diagnostics["starts"]
    assert [s["verified"] for s in tried] == [False, True], tried
    assert plan.status == PlanStatus.OPTIMAL
    assert plan.maneuver_count == len(ws.epochs_s)
    d = model.predict(p.x0, plan.maneuvers, np.arange(0.0, p.t_end_s, 60.0)).d_m
    assert float(np.min(d)) >= -100.0 - 0.01 and float(np.max(d)) <= 100.0 + 0.01, (np.min(d), np.max(d))


def test_mpc_survives_a_lost_navigation_fit() -> None:
    """A 5-year closed loop stopped with InputError 'margins.sigma_d_dot_mps = 0.3113 m/s is outside the allowed
    range' when the fit's σ went past the robust envelope's range. Observations with a 50 km σ (navigation lost)
    must give decisions, not an exception; once the σ is back to 20 m the controller plans again."""
    t = np.arange(0.0, 30 * DAY, 6 * 3600.0)
    forecast = DdotProfile(t, np.full(t.size, C))
    plant = PredictionModel.from_reference(REF, forecast)
    ctl = NlpMpcController(MpcSettings(-1000.0, 1000.0, replan_interval_s=12 * 3600.0), REF, forecast)
    x0 = DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey)
    rng = np.random.default_rng(3)
    for tk in np.arange(0.0, 6 * DAY, 300.0):
        d = float(plant.predict(x0, [], [tk]).d_m[0])
        sigma = 5e4 if tk < 3 * DAY else 20.0
        obs = Observation(float(tk), d + rng.normal(0.0, min(sigma, 5e3)), sigma, REF.a_m, REF.ex, REF.ey,
                          (REF.u_dot * tk) % (2 * math.pi))
        cmd = ctl.observe(obs)
        if cmd is not None:
            ctl.notify_executed(cmd, float(tk))
    lost = [d for d in ctl.decisions if d.t_s < 3 * DAY]
    from planner.mpc import MAX_SIGMA_D_DOT_MPS

    assert lost and max(d.sigma_d_dot_mps for d in lost) == MAX_SIGMA_D_DOT_MPS  # held at the range (it raised)
    assert any(d.t_s > 4 * DAY and d.sigma_d_m < 100.0 for d in ctl.decisions)
