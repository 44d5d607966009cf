"""Issue 18: event-triggered re-planning of nlp-mpc (``MpcSettings.keep_near_burns``, ``keep_coasting_plans``;
the rule in ``NlpMpcController._kept_plan``). The reference is brute force: the same loop re-planning at every
decision time. A kept decision must not change what the controller does: the same commands (times and sizes to the
last bit) and the same decision times, with fewer solves."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from models.reference import design_reference
from planner.bounds import count_lower_bound
from planner.mpc import MpcSettings, NlpMpcController
from planner.nlp import solve_problem
from planner.plan import PlanStatus
from planner.prediction import ControlProblem, DdotProfile, DriftState, PredictionModel
from tests.planner.test_mpc_block import run_on_prediction_plant

DAY = 86400.0
REF = design_reference(14, 9, 26, 10.5)
C = 7.4e-9  # m/s², a moderate-activity D'' at CBERS (≈ 55 m/day²)


def _run(keep: bool, band_m: float = 100.0, days: float = 14.0) -> tuple[list[tuple[float, float]],
                                                                          NlpMpcController]:
    t_grid = np.arange(0.0, 40 * DAY, 6 * 3600.0)
    dd = C * (1.0 + 0.3 * np.sin(2 * np.pi * t_grid / (27 * DAY)))
    plant = PredictionModel.from_reference(REF, DdotProfile(t_grid, 1.03 * dd))  # the plant is not the model
    settings = MpcSettings(-band_m, band_m, horizon_s=20 * DAY, keep_coasting_plans=keep, keep_near_burns=keep)
    ctl = NlpMpcController(settings, REF, DdotProfile(t_grid, dd))
    return run_on_prediction_plant(ctl, plant, days, 100000, 5), ctl


def test_event_triggered_replanning_equals_replanning_every_decision() -> None:
    brute, c_b = _run(False)
    event, c_e = _run(True)
    assert len(brute) >= 3
    assert event == brute  # the same commands, to the last bit
    assert [d.t_s for d in c_e.decisions] == [d.t_s for d in c_b.decisions]  # the same decision times
    kept = [d for d in c_e.decisions if d.status == "kept"]
    assert not any(d.status == "kept" for d in c_b.decisions)
    # near burns too: plans kept whose first burn is less than keep_min_lead_s (5 days) away
    assert len(kept) >= 0.25 * len(c_e.decisions)
    assert any(d.first_burn_s is not None and d.first_burn_s - d.t_s < 2 * DAY for d in kept)
    # a kept plan never had its first burn due before the next decision: no command came from a kept decision
    for d in kept:
        assert d.first_burn_s is not None and d.first_burn_s - d.t_s > c_e.settings.replan_interval_s


def test_kept_plan_is_refused_when_the_estimate_moves_its_first_burn() -> None:
    """The rule itself on one plan (rising track, first burn at the top ~2.6 days on): kept against its own
    prediction; refused once a change of D̂ moves the first burn by δt = ΔD/Ḋ_b into the guard around the 2-day
    threshold of the next decision time, or into the guard before the next decision."""
    prof = DdotProfile(np.arange(0.0, 30 * DAY, 6 * 3600.0), np.full(120, C))
    ctl = NlpMpcController(MpcSettings(-100.0, 100.0, horizon_s=20 * DAY), REF, prof)
    model = replace(PredictionModel.from_reference(REF, prof), gain_per_s=ctl.gain_per_s)
    x0 = DriftState(0.0, -90.0, 0.0, REF.ex, REF.ey)
    last = ControlProblem(model, x0, -100.0, 100.0, 20 * DAY, min_spacing_s=DAY, earliest_burn_s=0.0)
    plan = solve_problem(last, ctl._options, ctl._cache, strategy_label="nlp-mpc")
    assert plan.status == PlanStatus.OPTIMAL and plan.maneuvers
    ctl.last_plan, ctl.last_problem, ctl._solved = plan, last, (0.0, ctl.gain_per_s, -math.inf, ctl.bias_theta)
    t_b = plan.maneuvers[0].epoch_s
    v_b = float(model.predict(x0, [], [t_b]).d_dot_mps[0])
    assert 1.5 * DAY < t_b < 3.5 * DAY and v_b > 0.0

    def at(t_now: float, dd_m: float = 0.0) -> ControlProblem:
        y = model.predict(x0, [], [t_now])
        return last.replace(x0=DriftState(t_now, float(y.d_m[0]) + dd_m, float(y.d_dot_mps[0]), REF.ex, REF.ey),
                            horizon_s=20 * DAY - t_now, earliest_burn_s=t_now)

    guard = ctl.settings.keep_guard_s
    t1 = t_b - 2 * DAY - guard - 3600.0  # the first burn 1 h outside the guard of the 2-day threshold
    assert ctl._kept_plan(t1, at(t1)) is plan
    dd = 1.5 * 3600.0 * v_b  # moves the first burn 1.5 h: inside the guard
    assert ctl._kept_plan(t1, at(t1, dd)) is None
    assert ctl._kept_plan(t1, at(t1, -dd)) is None  # either way
    # 6 h decisions: kept while the first burn is clear of the next decision by the guard, never closer
    t2 = t_b - ctl.settings.replan_interval_s - guard - 1800.0
    assert ctl._kept_plan(t2, at(t2)) is plan
    t3 = t2 + 3600.0
    assert ctl._kept_plan(t3, at(t3)) is None
    # another gain (a burn was learnt) or a burn since: re-plan
    ctl._solved = (0.0, 1.01 * ctl.gain_per_s, -math.inf, ctl.bias_theta)
    assert ctl._kept_plan(t2, at(t2)) is None


def test_the_count_lower_bound_is_computed_for_the_commanding_decisions_only() -> None:
    """``solve_problem(with_lower_bound=False)`` gives the same plan without the bound; the controller computes it
    (planner.bounds.count_lower_bound of the decision's problem) for the decisions that command a burn."""
    t_grid = np.arange(0.0, 40 * DAY, 6 * 3600.0)
    model = PredictionModel.from_reference(REF, DdotProfile(t_grid, np.full(t_grid.size, C)))
    problem = ControlProblem(model, DriftState(0.0, -90.0, 0.0, REF.ex, REF.ey), -100.0, 100.0, 30 * DAY,
                             min_spacing_s=DAY)
    with_lb, without = (solve_problem(problem, with_lower_bound=b) for b in (True, False))
    assert without.count_lower_bound is None and with_lb.count_lower_bound == count_lower_bound(problem).count
    assert with_lb.maneuvers == without.maneuvers and with_lb.status == without.status
    burns, ctl = _run(True)
    commanding = [d for d in ctl.decisions if d.count_lower_bound is not None]
    assert len(commanding) == len(burns) == len(ctl.executed)
    for d, cmd in zip(commanding, ctl.executed, strict=True):
        assert f"(lower bound {d.count_lower_bound})" in cmd.reason and 0 < d.count_lower_bound <= d.count
