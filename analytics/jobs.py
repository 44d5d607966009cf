"""The built-in job kinds (run in the worker): fuel budgets period after period, and comparisons of
strategies on one case."""

from __future__ import annotations

import math
from datetime import timedelta
from typing import Any

from analytics.case import build_satellite
from analytics.outcome import JobContext, StrategyFn
from analytics.plan_path import run_strategy
from analytics.plan_result import request_hash, versions
from analytics.schema import DAYS_PER_YEAR, BudgetRequest, ComparisonRequest, PlanRequest
from models.errors import InputError


def _strategy_from(ctx: JobContext, name: str) -> StrategyFn:
    fn = ctx.strategies.get(name)
    if fn is None:
        raise InputError(f"strategy: {name} is not available in this build")
    strategy: StrategyFn = fn
    return strategy


def budget_job(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    """Propellant over ``years``: the scenario's strategy planned period after period of ``horizon_days``.

    Each period starts from the reference orbit at the ground-track position where the previous one
    ended (clamped into the band), with the mass left after the previous period. Preset profiles are
    regenerated per period from its start (they are one-period shapes); CelesTrak and inline profiles
    must cover the whole budget (checked at submission).
    """
    req = BudgetRequest.model_validate(inputs["request"])
    sc = req.scenario
    fn = _strategy_from(ctx, sc.strategy)
    total_days = req.years * DAYS_PER_YEAR
    period = sc.horizon_days
    n = int(math.ceil(total_days / period - 1e-9))
    base = sc.model_dump(mode="json")
    sat0, _ = build_satellite(sc)
    mass = sat0.mass_kg
    epoch = sc.epoch
    drift = sc.initial_state.drift_m
    periods: list[dict[str, Any]] = []
    spent = dv_total = 0.0
    count = 0
    exhausted_at: str | None = None
    space_weather: list[dict[str, Any]] = []
    ctx.progress(0.0, f"0/{n} periods")
    for k in range(n):
        days = min(period, total_days - k * period)
        body = dict(base)
        body["horizon_days"] = days
        body["fuel_budget_kg"] = None
        if k > 0:
            body["initial_state"] = {"kind": "on_reference", "epoch": epoch.isoformat(), "drift_m": drift}
        sat = dict(base["satellite"])
        sat["mass_kg"] = mass
        body["satellite"] = sat
        sub = PlanRequest.model_validate(body)
        result = run_strategy(fn, None, sub, rehearse=False)
        periods.append({
            "index": k, "start": epoch.isoformat(), "days": days, "status": result.status,
            "maneuvers": result.summary.maneuver_count, "total_dv_mps": result.summary.total_dv_mps,
            "propellant_kg": result.summary.propellant_kg, "mass_start_kg": mass,
            "mass_end_kg": result.summary.final_mass_kg, "message": result.message,
        })
        sw = result.provenance.get("space_weather")
        if isinstance(sw, dict):
            space_weather.append(sw)
        spent += result.summary.propellant_kg
        dv_total += result.summary.total_dv_mps
        count += result.summary.maneuver_count
        mass = result.summary.final_mass_kg
        if sc.fuel_budget_kg is not None and exhausted_at is None and spent > sc.fuel_budget_kg:
            exhausted_at = epoch.isoformat()
        if result.prediction is not None and result.prediction.drift_m:
            drift = min(max(result.prediction.drift_m[-1], sc.deadband.min_m), sc.deadband.max_m)
        epoch = epoch + timedelta(days=days)
        ctx.progress((k + 1) / n, f"{k + 1}/{n} periods")
    return {
        "kind": "budget", "strategy": sc.strategy, "years": req.years, "period_days": period, "periods": periods,
        "maneuver_count": count, "total_dv_mps": dv_total, "total_propellant_kg": spent,
        "propellant_per_year_kg": spent / req.years, "initial_mass_kg": sat0.mass_kg, "final_mass_kg": mass,
        "fuel_budget_kg": sc.fuel_budget_kg,
        "within_budget": None if sc.fuel_budget_kg is None else spent <= sc.fuel_budget_kg,
        "budget_exceeded_in_period_starting": exhausted_at,
        "provenance": {"versions": versions(), "request_sha256": request_hash(req), "random_seed": None,
                       "space_weather": [space_weather[0], space_weather[-1]] if space_weather else [],
                       "method": "strategy planned per period from the reference orbit; drift carried over; "
                                 "no closed-loop verification"},
    }


def comparison_job(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    """The scenario planned by each requested strategy; counts, ΔV, propellant and predicted band use."""
    req = ComparisonRequest.model_validate(inputs["request"])
    rows: list[dict[str, Any]] = []
    for k, name in enumerate(req.strategies):
        sub = PlanRequest.model_validate({**req.scenario.model_dump(mode="json"), "strategy": name})
        result = run_strategy(_strategy_from(ctx, name), ctx.verifier, sub, rehearse=False)
        pred = result.prediction
        rows.append({
            "strategy": name, "status": result.status, "message": result.message,
            "maneuver_count": result.summary.maneuver_count, "total_dv_mps": result.summary.total_dv_mps,
            "propellant_kg": result.summary.propellant_kg,
            "predicted_min_drift_m": None if pred is None else pred.min_drift_m,
            "predicted_max_drift_m": None if pred is None else pred.max_drift_m,
            "predicted_inside_band": None if pred is None else pred.inside_band,
            "verification": result.verification.status,
        })
        ctx.progress((k + 1) / len(req.strategies), f"{name} planned")
    return {"kind": "comparison", "level": "plan (each strategy's own prediction; closed loop when a verifier is "
                                          "registered)", "rows": rows,
            "provenance": {"versions": versions(), "request_sha256": request_hash(req), "random_seed": None}}


