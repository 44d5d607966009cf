"""PlanOptions.mu_strategy (IPOPT's barrier update; 'monotone' is the receding horizon's, planner.mpc): the monotone
rule reaches the same optimum as the adaptive one: the analytic count and minimum ΣΔa of a constant-D'' horizon
(Kuga Eq 12: test_constant_ddot_plan_meets_the_kuga_count_and_the_minimum_delta_a in tests/planner/test_nlp.py,
run with both rules), and the adaptive rule's plan on an MPC-style re-plan."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from models.errors import InputError
from models.reference import design_reference
from planner.nlp import PlanOptions, solve_problem
from planner.plan import PlanStatus
from planner.prediction import ControlProblem, DdotProfile, DriftState, PredictionModel

DAY = 86400.0
REF = design_reference(14, 9, 26, 10.5)
C = 7.4e-9  # m/s², moderate activity at CBERS


def test_monotone_and_adaptive_barrier_give_the_same_receding_horizon_plan() -> None:
    t = np.arange(0.0, 100 * DAY, 6 * 3600.0)
    dd = C * (1.0 + 0.3 * np.sin(2 * np.pi * t / (27 * DAY)))
    model = PredictionModel.from_reference(REF, DdotProfile(t, dd))
    problem = ControlProblem(model, DriftState(0.5 * DAY, -60.0, 0.0, REF.ex, REF.ey), -100.0, 95.0, 90 * DAY,
                             min_spacing_s=DAY, earliest_burn_s=0.5 * DAY)
    base = PlanOptions(n_starts=1, time_limit_s=5.0, min_spacing_s=DAY, first_burn_late_weight=1.0,
                       terminal="drift_rate", max_iter=300)
    a, m = (solve_problem(problem, replace(base, mu_strategy=mu)) for mu in ("adaptive", "monotone"))
    assert a.status == m.status == PlanStatus.OPTIMAL and a.maneuver_count == m.maneuver_count >= 10
    assert m.total_dv_mps == pytest.approx(a.total_dv_mps, rel=1e-5)
    assert max(abs(x.epoch_s - y.epoch_s) for x, y in zip(a.maneuvers, m.maneuvers, strict=True)) < 600.0
    assert m.diagnostics["ipopt"]["iterations"] < a.diagnostics["ipopt"]["iterations"]


def test_mu_strategy_bad_input_names_the_field() -> None:
    with pytest.raises(InputError, match="mu_strategy"):
        PlanOptions(mu_strategy="probing")  # type: ignore[arg-type]
