"""The built-in job kinds (run in the worker): fuel budgets period after period, and comparisons of
strategies on one case."""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta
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


def budget_spec(req: BudgetRequest) -> Any:
    """The Monte Carlo budget (``analytics.budget.BudgetSpec``) of a request: the scenario's satellite, reference,
    band, initial D, epoch (its UTC day) and solar profile over the whole mission, the request's uncertainty."""
    from analytics import budget as budget_mod
    from analytics.case import build_profile, build_reference

    sc = req.scenario
    band = sc.deadband
    if abs(band.min_m + band.max_m) > 1e-9 * max(abs(band.max_m), 1.0):
        raise InputError(f"scenario.deadband: [{band.min_m:g}, {band.max_m:g}] m is not symmetric; the Monte Carlo "
                         "budget needs min_m = -max_m")
    sat, _ = build_satellite(sc)
    epoch = sc.epoch.astimezone(UTC)
    day = datetime(epoch.year, epoch.month, epoch.day, tzinfo=UTC)
    profile = build_profile(sc.model_copy(update={"initial_state": sc.initial_state.model_copy(update={"epoch": day})}),
                            span_days=req.years * DAYS_PER_YEAR + 4.0)
    strategy = req.strategy or sc.strategy
    u = req.uncertainty
    return budget_mod.BudgetSpec(
        years=req.years, samples=req.samples, seed=req.seed, start=day, profile=profile, deadband_m=band.max_m,
        strategy="nlp" if strategy == "milp" else strategy, satellite=sat, reference=build_reference(sc),
        drift0_m=sc.initial_state.drift_m, solar_uncertainty=u.solar_forecast_error,
        geomagnetic_storms=u.geomagnetic_storms, storm_rate_per_year=u.storm_rate_per_year,
        drag_sigma_pct=u.drag_area_cd_sigma_pct, isp_sigma_pct=u.isp_sigma_pct,
        magnitude_error_pct=u.magnitude_error_pct, pointing_sigma_deg=u.pointing_sigma_deg,
        nav_sigma_d_m=u.navigation_sigma_d_m, nav_sigma_ddot_m_per_day=u.navigation_sigma_d_dot_m_per_day)


def monte_carlo_budget_job(req: BudgetRequest, ctx: JobContext) -> dict[str, Any]:
    """The Monte Carlo budget of ``req`` (``samples`` >= 1) in this worker process."""
    from analytics import budget as budget_mod

    spec = budget_spec(req)
    ctx.progress(0.0, "basis")
    res = budget_mod.run_budget(spec, progress=lambda done, total: ctx.progress(done / total, f"{done}/{total} tasks"))
    out = res.to_dict()
    out["provenance"].update({"request_sha256": request_hash(req), "random_seed": req.seed,
                              "epoch_note": f"the mission starts at {spec.epoch.isoformat()} (the scenario epoch's "
                                            "UTC day), on the reference orbit at the scenario's D"})
    if (req.strategy or req.scenario.strategy) == "milp":
        out["provenance"]["strategy_note"] = "milp budgets with the nlp stand-in (the same minimum-fuel structure)"
    if req.scenario.ltdn_band_min is not None:
        out["out_of_plane"] = mission_out_of_plane(req)
        out["in_plane_propellant_kg"] = out["propellant_kg"]  # the Monte Carlo figures are the in-plane part
        out["total_propellant_p50_kg"] = out["propellant_kg"]["p50"] + out["out_of_plane"]["propellant_kg"]
    return {"kind": "budget", "method": "monte_carlo", **out,
            "links": {"fan_chart": f"/v1/jobs/{ctx.job_id}/fan.png"}}


def mission_out_of_plane(req: BudgetRequest) -> dict[str, Any]:
    """The out-of-plane part of a mission budget (``scenario.ltdn_band_min``): the conservative LTDN law's
    schedule over the whole mission from the scenario's state (analytics.ltdn_plan, the plans' own method),
    deterministic - the fast model's Monte Carlo covers the in-plane part only."""
    from dataclasses import replace

    from analytics.case import build_case
    from analytics.ltdn_plan import ltdn_part
    from analytics.outcome import PlanOutcome
    from planner.plan import Plan, PlanStatus

    sc = replace(build_case(req.scenario, with_profile=False), horizon_s=req.years * DAYS_PER_YEAR * 86400.0)
    empty = PlanOutcome(plan=Plan(strategy=req.scenario.strategy, status=PlanStatus.OPTIMAL, horizon_s=sc.horizon_s,
                                  message="in-plane part not planned here"))
    part = ltdn_part(req.scenario, empty, sc)
    ms = part.schedule.maneuvers
    return {"count": len(ms), "node_burns": sum(len(m.burns) for m in ms),
            "dv_mps": float(sum(m.total_dv_mps for m in ms)), "propellant_kg": float(sum(m.propellant_kg for m in ms)),
            "delta_i_deg": [math.degrees(m.delta_i_rad) for m in ms],
            "max_excursion_min": part.report.max_excursion_min, "half_band_min": part.report.half_band_min,
            "method": "conservative LTDN law over the mission (planner.ltdn_schedule; " + part.report.method
                      + "); deterministic, propellant at the initial mass"}


def budget_job(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    """Propellant over ``years``. ``samples`` >= 1: the Monte Carlo budget (``monte_carlo_budget_job``).
    Otherwise the scenario's strategy planned period after period of ``horizon_days``.

    Each period starts from the state the previous one left: its ground-track position D (clamped into the
    band), its mean semi-major axis offset (hence D-dot) as the plan's prediction ends, and the mass left.
    The solar profile is built once for the whole budget (a preset's shape runs on across periods) and each
    period plans on its slice; CelesTrak and inline profiles must cover the whole budget (checked at
    submission).
    """
    req = BudgetRequest.model_validate(inputs["request"])
    if req.samples >= 1:
        return monte_carlo_budget_job(req, ctx)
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
    a_offset = 0.0
    whole = _whole_profile(req)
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
            body["initial_state"] = {"kind": "on_reference", "epoch": epoch.isoformat(), "drift_m": drift,
                                     "mean_a_offset_m": a_offset}
        if whole is not None:
            body["solar_profile"] = _inline_slice(whole, epoch, days)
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
            **{f"{part}_{k}": getattr(result.summary, f"{part}_{k}") for part in ("in_plane", "out_of_plane")
               for k in ("count", "dv_mps", "propellant_kg")},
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
            if result.prediction.mean_a_offset_m:
                a_offset = min(max(float(result.prediction.mean_a_offset_m[-1]), -5000.0), 5000.0)
        epoch = epoch + timedelta(days=days)
        ctx.progress((k + 1) / n, f"{k + 1}/{n} periods")
    return {
        "kind": "budget", "strategy": sc.strategy, "years": req.years, "period_days": period, "periods": periods,
        "maneuver_count": count, "total_dv_mps": dv_total, "total_propellant_kg": spent,
        **{f"{part}_{k}": sum(p[f"{part}_{k}"] for p in periods) for part in ("in_plane", "out_of_plane")
           for k in ("count", "dv_mps", "propellant_kg")},
        # a rate over whole years only: a fraction of a year is no sample of a year's activity (91 days of a
        # high-flux preset extrapolated x4 overstated it)
        "propellant_per_year_kg": spent / req.years if req.years >= 1.0 else None,
        "initial_mass_kg": sat0.mass_kg, "final_mass_kg": mass,
        "fuel_budget_kg": sc.fuel_budget_kg,
        "within_budget": None if sc.fuel_budget_kg is None else spent <= sc.fuel_budget_kg,
        "budget_exceeded_in_period_starting": exhausted_at,
        "provenance": {"versions": versions(), "request_sha256": request_hash(req), "random_seed": None,
                       "space_weather": [space_weather[0], space_weather[-1]] if space_weather else [],
                       "method": "strategy planned per period, each from the state the previous left (D, mean a "
                                 "offset from the plan's prediction, mass; the e vector restarts frozen); one solar "
                                 "profile across periods; no closed-loop verification per period (samples >= 1 for "
                                 "the Monte Carlo)"
                                 + ("; LTDN (ltdn_band_min): each period starts at the reference local time, so "
                                    "out-of-plane maneuvers are planned only within a period - give horizon_days "
                                    "the mission's length for the mission's out-of-plane budget"
                                    if sc.ltdn_band_min is not None else "")},
    }


def _whole_profile(req: BudgetRequest) -> Any:
    """A preset profile built once over the whole budget (None for CelesTrak and inline profiles, which already
    are absolute series)."""
    from analytics.case import build_profile
    from analytics.schema import PresetProfile

    sc = req.scenario
    if not isinstance(sc.solar_profile, PresetProfile):
        return None
    return build_profile(sc, span_days=req.years * DAYS_PER_YEAR + 4.0)


def _inline_slice(profile: Any, epoch: datetime, days: float) -> dict[str, Any]:
    """The days of ``profile`` covering ``epoch`` .. ``epoch + days`` (+2) as an inline profile (3-hourly ap)."""
    d0 = int((datetime(epoch.year, epoch.month, epoch.day, tzinfo=UTC) - profile.start).days)
    n = min(int(math.ceil(days)) + 3, profile.n_days - d0)
    rows = [{"date": profile.date_of(d0 + j).isoformat(), "f107_sfu": float(profile.f107_sfu[d0 + j]),
             "f107a_sfu": float(profile.f107a_sfu[d0 + j]), "ap_3h": [float(x) for x in profile.ap[d0 + j]]}
            for j in range(n)]
    return {"kind": "inline", "name": "budget-period", "flag": "predicted", "days": rows}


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


