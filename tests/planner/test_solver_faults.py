"""Solver faults of the optimal planner (planner/nlp.py): IPOPT failures, iteration and wall-time limits
and non-finite numbers end as plan statuses (or, for bad input, an ``InputError`` naming the field, the
value and the allowed range); a fallback plan is labelled as such; no NaN or infinity is ever returned.

IPOPT's return statuses are the ``ApplicationReturnStatus`` names of Ipopt's ``IpReturnCodes_inc.h``
(Wächter & Biegler, Math. Prog. 106, 2006; CasADi passes them through as ``stats()['return_status']``).
Faults IPOPT cannot be made to produce on demand (an ``Invalid_Number_Detected`` with NaN iterates) are
injected by wrapping ``planner.nlp._solve_once``: the real solve runs, its answer is then corrupted.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

import planner.nlp as nlp
from models.errors import InputError
from models.reference import design_reference
from models.satellite import preset
from planner.nlp import PlanOptions, map_ipopt_status, plan_optimal
from planner.plan import Plan, PlanStatus
from planner.prediction import DdotProfile, DriftState, PredictionModel
from tests.planner.test_properties import _non_finite

DAY = 86400.0
REF = design_reference(14, 9, 26, 10.5)  # CBERS-3/4 (DESIGN.md)
SAT = preset("cbers")
C = 7.4e-9  # m/s^2, CBERS D'' (tests/planner/test_nlp.py)
HALF = 100.0  # m: a tight band, several burns in 60 days
DAYS = 60


def _forecast(days: int = DAYS) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, (days + 1) * DAY + 1.0, 6 * 3600.0)
    return t, C * (1.0 + 0.3 * np.sin(2 * np.pi * t / (27 * DAY)))


def _plan(options: PlanOptions) -> Plan:
    t, dd = _forecast()
    return plan_optimal(REF, t, dd, 0.0, 0.0, (-HALF, HALF), DAYS * DAY, SAT, options)


def _inside_band(plan: Plan) -> None:
    """Independent dense check of the returned burns with the numpy prediction (not the planner's claim)."""
    t, dd = _forecast()
    model = PredictionModel.from_reference(REF, DdotProfile(t, dd))
    d = model.predict(DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey), plan.maneuvers,
                      np.linspace(0.0, DAYS * DAY, 30001)).d_m
    assert float(np.max(np.abs(d))) <= HALF + 0.6


def _assert_fallback(plan: Plan, ipopt_status: str) -> None:
    assert plan.status == PlanStatus.DEGRADED, (plan.status, plan.message)
    label = plan.diagnostics["fallback"]
    assert label in ("the warm start", "IPOPT's last iterate")
    assert ipopt_status in plan.message and label in plan.message and "not proven optimal" in plan.message
    assert plan.maneuvers and all(f"({label})" in m.reason for m in plan.maneuvers)  # every burn says so
    assert {s["return_status"] for s in plan.diagnostics["starts"]} == {ipopt_status}
    assert plan.diagnostics["verification"]["band_violation_m"] == 0.0
    assert _non_finite(plan) == []
    _inside_band(plan)


# --------------------------------------------------------------------------------------------------
# real IPOPT limits
# --------------------------------------------------------------------------------------------------
def test_iteration_limit_returns_the_verified_fallback_labelled() -> None:
    plan = _plan(PlanOptions(max_iter=1, n_starts=1))
    _assert_fallback(plan, "Maximum_Iterations_Exceeded")


def test_wall_time_limit_returns_the_verified_fallback_labelled() -> None:
    plan = _plan(PlanOptions(time_limit_s=1e-6, n_starts=1))
    _assert_fallback(plan, "Maximum_WallTime_Exceeded")


def test_a_limit_with_an_unmeetable_budget_is_a_limit_status_without_a_plan() -> None:
    """No fallback passes the check (the budget cannot be met) and phase 1 is cut by the same limit, so
    infeasibility is not proven either: the answer is ``limit`` with IPOPT's status, and no burns."""
    plan = _plan(PlanOptions(max_iter=1, n_starts=1, dv_budget_mps=0.005))
    assert plan.status == PlanStatus.LIMIT, (plan.status, plan.message)
    assert "Maximum_Iterations_Exceeded" in plan.message and "phase 1" in plan.message
    assert plan.maneuvers == () and "fallback" not in plan.diagnostics
    assert _non_finite(plan) == []


def test_the_same_budget_without_the_limit_is_infeasible_with_a_reason() -> None:
    plan = _plan(PlanOptions(n_starts=1, dv_budget_mps=0.005))
    assert plan.status == PlanStatus.INFEASIBLE
    assert plan.infeasibility is not None and plan.infeasibility.constraint == "fuel_budget"
    assert plan.infeasibility.unit == "m/s" and plan.infeasibility.shortfall > 0.0
    assert _non_finite(plan) == []


# --------------------------------------------------------------------------------------------------
# injected IPOPT failures
# --------------------------------------------------------------------------------------------------
def _corrupting(real: Any) -> Any:
    def solve_once(*args: Any, **kwargs: Any) -> Any:
        sol = real(*args, **kwargs)
        return dataclasses.replace(sol, status=map_ipopt_status("Invalid_Number_Detected"),
                                   return_status="Invalid_Number_Detected", x=np.full_like(sol.x, np.nan),
                                   f=math.nan)
    return solve_once


# A start whose IPOPT answer is non-finite is a solver fault: never verified (PredictionModel.predict would
# reject NaN epochs as *bad input*), answered by the verified fallback or a numerical status.


def test_nan_iterates_from_ipopt_fall_back_to_the_warm_start(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(nlp, "_solve_once", _corrupting(nlp._solve_once))
    plan = _plan(PlanOptions(n_starts=1))
    _assert_fallback(plan, "Invalid_Number_Detected")
    assert plan.diagnostics["fallback"] == "the warm start"  # the NaN iterate itself is never used


def test_failure_with_nothing_verifiable_is_a_numerical_status(monkeypatch: pytest.MonkeyPatch) -> None:
    """IPOPT fails everywhere (phase 1 too) and no candidate passes the independent check: a status and a
    message, no maneuvers, no NaN -- never a plan the planner cannot stand behind."""
    monkeypatch.setattr(nlp, "_solve_once", _corrupting(nlp._solve_once))
    real_verify = nlp.verify_schedule

    def failing_verify(*args: Any, **kwargs: Any) -> Any:
        return dataclasses.replace(real_verify(*args, **kwargs), band_violation_m=25.0)

    monkeypatch.setattr(nlp, "verify_schedule", failing_verify)
    plan = _plan(PlanOptions(n_starts=1))
    assert plan.status == PlanStatus.NUMERICAL, (plan.status, plan.message)
    assert "Invalid_Number_Detected" in plan.message and "phase 1" in plan.message
    assert plan.maneuvers == () and plan.infeasibility is None
    assert _non_finite(plan) == []


# --------------------------------------------------------------------------------------------------
# non-finite input: InputError naming the field, the value and what is allowed
# --------------------------------------------------------------------------------------------------
def _nan_at(k: int, value: float = math.nan) -> tuple[np.ndarray, np.ndarray]:
    t, dd = _forecast()
    dd = dd.copy()
    dd[k] = value
    return t, dd


BAD_FORECASTS = [
    ("nan in the D'' table", *_nan_at(5), r"ddot_mps2\[5\] = nan is not finite; finite values are required"),
    ("inf in the D'' table", *_nan_at(0, math.inf), r"ddot_mps2\[0\] = inf is not finite"),
    ("-inf in the D'' table", *_nan_at(200, -math.inf), r"ddot_mps2\[200\] = -inf is not finite"),
    ("a D'' far beyond drag", *_nan_at(7, 1e-3), r"ddot_mps2\[7\] = 0.001 m/s\^2 is outside the allowed range"),
    ("nan in the time grid", np.where(np.arange(_forecast()[0].size) == 3, np.nan, _forecast()[0]), _forecast()[1],
     r"t_grid_s\[3\] = nan is not finite"),
    ("a time grid not increasing", np.concatenate(([0.0, 0.0], _forecast()[0][2:])), _forecast()[1],
     r"t_grid_s\[1\] = 0.0 s is not greater than t_grid_s\[0\] = 0.0 s"),
    ("tables of different lengths", _forecast()[0], _forecast()[1][:-1], r"ddot_mps2: \d+ samples, but t_grid_s"),
]


@pytest.mark.parametrize(("what", "t", "dd", "message"), BAD_FORECASTS, ids=[b[0] for b in BAD_FORECASTS])
def test_bad_forecast_is_an_input_error_naming_the_sample(what: str, t: np.ndarray, dd: np.ndarray,
                                                          message: str) -> None:
    with pytest.raises(InputError, match=message):
        plan_optimal(REF, t, dd, 0.0, 0.0, (-HALF, HALF), DAYS * DAY, SAT)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"d0_m": math.nan}, r"d_m = nan is not finite"),
    ({"d_dot0_mps": math.inf}, r"d_dot_mps = inf is not finite"),
    ({"deadband_m": (math.nan, HALF)}, r"d_min_m = nan m is not finite"),
    ({"horizon_s": math.inf}, r"horizon_s = inf s is not finite"),
    ({"horizon_s": 400 * DAY}, r"horizon: .* is outside the allowed range"),
    ({"ex0": math.nan}, r"ex = nan is not finite"),
])
def test_non_finite_state_or_request_is_an_input_error(kwargs: dict[str, Any], message: str) -> None:
    t, dd = _forecast()
    args: dict[str, Any] = {"d0_m": 0.0, "d_dot0_mps": 0.0, "deadband_m": (-HALF, HALF), "horizon_s": DAYS * DAY,
                            **kwargs}
    extra = {k: v for k, v in args.items() if k in ("ex0",)}
    with pytest.raises(InputError, match=message):
        plan_optimal(REF, t, dd, args["d0_m"], args["d_dot0_mps"], args["deadband_m"], args["horizon_s"], SAT,
                     **extra)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"time_limit_s": math.nan}, r"options.time_limit_s = nan s is outside the allowed range \(0, 3600\] s"),
    ({"time_limit_s": 0.0}, r"options.time_limit_s = 0.0 s is outside the allowed range"),
    ({"max_iter": 0}, r"options.max_iter = 0 is outside the allowed range 1..100000"),
    ({"tol": math.inf}, r"options.tol = inf is outside the allowed range"),
    ({"regularization": math.nan}, r"options.regularization = nan is outside the allowed range \[0, 1\]"),
    ({"propellant_budget_kg": math.nan}, r"options.propellant_budget_kg = nan kg is outside the allowed range"),
])
def test_non_finite_solver_options_are_input_errors(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(InputError, match=message):
        PlanOptions(**kwargs)


# --------------------------------------------------------------------------------------------------
# the status vocabulary: every IPOPT return status has a plan status, and only success is "optimal"
# --------------------------------------------------------------------------------------------------
IPOPT_RETURN_STATUS = {  # Ipopt IpReturnCodes_inc.h, ApplicationReturnStatus
    "Solve_Succeeded": PlanStatus.OPTIMAL,
    "Solved_To_Acceptable_Level": PlanStatus.DEGRADED,
    "Feasible_Point_Found": PlanStatus.DEGRADED,
    "Infeasible_Problem_Detected": PlanStatus.INFEASIBLE,
    "Search_Direction_Becomes_Too_Small": PlanStatus.NUMERICAL,
    "Diverging_Iterates": PlanStatus.NUMERICAL,
    "User_Requested_Stop": PlanStatus.LIMIT,
    "Maximum_Iterations_Exceeded": PlanStatus.LIMIT,
    "Restoration_Failed": PlanStatus.NUMERICAL,
    "Error_In_Step_Computation": PlanStatus.NUMERICAL,
    "Maximum_CpuTime_Exceeded": PlanStatus.LIMIT,
    "Maximum_WallTime_Exceeded": PlanStatus.LIMIT,
    "Not_Enough_Degrees_Of_Freedom": PlanStatus.INVALID_INPUT,
    "Invalid_Problem_Definition": PlanStatus.INVALID_INPUT,
    "Invalid_Option": PlanStatus.INVALID_INPUT,
    "Invalid_Number_Detected": PlanStatus.NUMERICAL,
    "Unrecoverable_Exception": PlanStatus.NUMERICAL,
    "NonIpopt_Exception_Thrown": PlanStatus.NUMERICAL,
    "Insufficient_Memory": PlanStatus.NUMERICAL,
    "Internal_Error": PlanStatus.NUMERICAL,
}


def test_every_ipopt_return_status_maps_to_a_plan_status() -> None:
    assert {name: map_ipopt_status(name) for name in IPOPT_RETURN_STATUS} == IPOPT_RETURN_STATUS
    for unknown in ("", "Solve_Succeeded ", "solve_succeeded", "Unknown"):
        assert map_ipopt_status(unknown) == PlanStatus.NUMERICAL  # never optimal by accident
