"""Benchmarks of the optimal planner (issue 5): solve times, counts against the proven lower bound, and the
open-loop plan executed in the Cowell truth simulator.

    PYTHONPATH=. python -m benchmarks.planner [--quick] [--sections speed,truth,closed-loop] [--workers 2]

Each section writes benchmarks/results/planner_<section>.md.

Sections (tables printed and written as Markdown):

1. Solve time of ``plan_optimal`` for a 1-year horizon (the four variable-amplitude scenarios of
   ``../shared/reference/galski_orlando_results.csv``: moderate/critical x ±3900/±100 m), cold (a fresh
   solver cache per request, what the CLI does) and warm (cache shared across requests), median of
   several runs; 5-year horizons; one 90-day receding-horizon (MPC) step; the HiGHS integer model.
2. Counts: maneuver_count vs count_lower_bound (proven, window greedy) and Galski & Orlando's counts.
3. Open-loop verification in the truth (TruthPropagator, full force model, NRLMSIS 2.1): each maneuver is
   executed by the plan path's one executor (``analytics.targeting.execute``: its two tangential burns at
   u1 and u1 + 180°, the pair centred on the planned epoch); D is the orbit average
   (models.propagator.orbit_average). The planner's model: D'' from
   the mean-element model for the true solar profile (held at the reference a) and the mean-element
   model's dḊ/dΔa. Two executions:

   * *as planned*: the sizes as planned, no feedback at all for a year;
   * *perfect knowledge*: the plan made with a small margin (1 % of the half band, ≥ 7 m, for the in-arc
     model error), then executed with the true state known at every burn: each size is re-aimed in order
     against the truth so the arc reaches the plan's D at the next planned burn
     (``analytics.targeting.target_in_truth``, what every API plan now does); epochs
     and count stay the plan's. Round 0 plans on the forecast model; round 1 re-plans on D'' and dḊ/dΔa
     identified from round 0's truth run (``analytics.targeting.identify``) — the model a perfectly
     informed planner has.
4. Closed loop (``--sections closed-loop``): nlp-mpc against the Galski law, same truth, noise and seed.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from analytics import targeting
from models import spaceweather
from models.reference import ReferenceOrbit, design_reference
from models.satellite import preset
from models.truth import default_truth, mean_element_model
from planner.bounds import count_lower_bound
from planner.milp import milp_plan
from planner.nlp import PlanOptions, SolverCache, plan_optimal, solve_problem
from planner.plan import Plan
from planner.prediction import (
    ControlProblem,
    DdotProfile,
    DriftState,
    Margins,
    PredictionModel,
    ddot_profile_from_mean_model,
    drift_gain_from_mean_model,
    drift_rate_from_mean_model,
)

DAY = 86400.0
EPOCH = datetime(2001, 1, 1, tzinfo=UTC)
REFERENCE_CSV = Path(__file__).resolve().parents[2] / "shared" / "reference" / "galski_orlando_results.csv"
SCENARIOS = (("moderate", 3900.0), ("moderate", 100.0), ("critical", 3900.0), ("critical", 100.0))
GRID_STEP_S = 6 * 3600.0  # D'' forecast grid
TRUTH_SAMPLE_S = 120.0
MARGIN_FRACTION = 0.01  # perfect-knowledge margin: 1 % of the half-band (in-arc model error) ...
MARGIN_MIN_M = 7.0  # ... and at least this (orbit-averaged D keeps a few metres of unmodelled terms)


def galski_rows() -> dict[tuple[str, float], dict[str, str]]:
    out: dict[tuple[str, float], dict[str, str]] = {}
    if not REFERENCE_CSV.exists():
        return out
    lines = [ln for ln in REFERENCE_CSV.read_text().splitlines() if ln and not ln.startswith("#")]
    for row in csv.DictReader(lines):
        if row["law"] == "variable":
            out[(row["profile"], float(row["d_max_m"]))] = row
    return out


@dataclass
class Scenario:
    name: str
    ref: ReferenceOrbit
    prop: Any
    mp: Any
    ini: Any
    t_grid: np.ndarray
    profile: DdotProfile
    v0: float
    days: int


def build(profile_name: str, days: int) -> Scenario:
    ref = design_reference(14, 9, 26, 10.5)
    prof = spaceweather.preset(profile_name, start=EPOCH, days=days + 2)
    prop = default_truth(preset("cbers"), EPOCH, prof, ref)
    mp, ini = mean_element_model(prop, ref)
    tg = np.arange(0.0, (days + 1) * DAY + 1.0, GRID_STEP_S)
    ddot = ddot_profile_from_mean_model(mp, ini, tg, hold_reference_a=True)
    return Scenario(profile_name, ref, prop, mp, ini, tg, ddot, drift_rate_from_mean_model(mp, ini), days)


def md_table(headers: list[str], rows: list[list[Any]]) -> str:
    def fmt(x: Any) -> str:
        if isinstance(x, float):
            return f"{x:.4g}" if abs(x) < 1e4 else f"{x:.0f}"
        return str(x)

    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------
# speed
# --------------------------------------------------------------------------------------------------
def time_plan(sc: Scenario, half: float, horizon_days: float, reps: int, warm: bool) -> tuple[float, Plan]:
    cache = SolverCache()
    times = []
    plan: Plan | None = None
    sat = preset("cbers")
    for _ in range(reps):
        c = cache if warm else SolverCache()
        t0 = time.perf_counter()
        plan = plan_optimal(sc.ref, sc.t_grid, sc.profile.ddot_mps2, 0.0, sc.v0, (-half, half), horizon_days * DAY,
                            sat, cache=c)
        times.append(time.perf_counter() - t0)
    assert plan is not None
    return statistics.median(times), plan


def speed_section(quick: bool) -> tuple[str, dict[tuple[str, float], Plan]]:
    reps = 3 if quick else 7
    rows = []
    plans: dict[tuple[str, float], Plan] = {}
    galski = galski_rows()
    scen = {name: build(name, 365) for name in ("moderate", "critical")}
    for name, half in SCENARIOS:
        sc = scen[name]
        cold, plan = time_plan(sc, half, 365, reps, warm=False)
        warm, _ = time_plan(sc, half, 365, reps, warm=True)
        plans[(name, half)] = plan
        g = galski.get((name, half), {})
        rows.append([name, f"±{half:.0f}", plan.status.value, plan.maneuver_count, plan.count_lower_bound,
                     plan.count_gap, plan.diagnostics["lower_bound"]["kuga_cover"], g.get("maneuvers", "-"),
                     round(plan.total_delta_a_m, 1), g.get("total_delta_a_m", "-"), round(plan.total_dv_mps, 4),
                     round(plan.propellant_kg, 3), round(cold, 3), round(warm, 3)])
    out = ["## 1-year plans (D'' forecast from the mean-element model, 6 h grid)", "",
           md_table(["profile", "band m", "status", "count", "lower bound", "gap", "Kuga cover bound",
                     "Galski count", "ΣΔa m", "Galski ΣΔa m", "ΔV m/s", "propellant kg",
                     f"solve cold s (median of {reps})", f"solve warm s (median of {reps})"], rows), "",
           "Galski & Orlando's counts are their closed-loop autonomous law (navigation noise, smoothing); ours are "
           "open-loop optimal plans on the forecast model: the lower bound applies to any plan with that model. "
           "ΣΔa is below the natural decay because the min-ΔV plan leaves the track at the top of the band at the "
           "horizon end (a horizon effect; MPC uses a terminal cost instead).", ""]
    # 5 years
    reps5 = 2 if quick else 3
    sc5 = build("moderate", 5 * 365)
    rows5 = []
    for half in (3900.0, 100.0):
        cold, plan = time_plan(sc5, half, 5 * 365, reps5, warm=False)
        rows5.append([f"±{half:.0f}", plan.status.value, plan.maneuver_count, plan.count_lower_bound, round(cold, 3)])
    out += ["## 5-year plans (moderate trend stretched over 5 years: 165 → 115 sfu, 27-day ripple)", "",
            md_table(["band m", "status", "count", "lower bound", f"solve s (median of {reps5})"], rows5), ""]
    # MPC step: 90-day solves from states along the 1-year plans
    mpc_rows = []
    for name, half in (("moderate", 100.0), ("moderate", 3900.0), ("critical", 100.0)):
        sc = scen[name]
        plan = plans[(name, half)]
        model = PredictionModel.from_reference(sc.ref, sc.profile)
        x0 = DriftState(0.0, 0.0, sc.v0, sc.ref.ex, sc.ref.ey)
        starts = np.linspace(5 * DAY, 270 * DAY, 8 if quick else 24)
        track = model.predict(x0, plan.maneuvers, starts)
        opts = PlanOptions(n_starts=1, time_limit_s=5.0, first_burn_late_weight=1.0, terminal="drift_rate",
                           max_iter=300)
        cache = SolverCache()
        ts = []
        for k, t0 in enumerate(starts):
            xs = DriftState(float(t0), float(np.clip(track.d_m[k], -half, half)), float(track.d_dot_mps[k]),
                            sc.ref.ex, sc.ref.ey)
            p = ControlProblem(model, xs, -half, half, 90 * DAY,
                               margins=Margins(sigma_d_m=2.0, sigma_d_dot_mps=2e-6, n_sigma=3.0))
            w0 = time.perf_counter()
            solve_problem(p, opts, cache)
            ts.append(time.perf_counter() - w0)
        mpc_rows.append([name, f"±{half:.0f}", len(ts), round(statistics.median(ts), 3), round(max(ts), 3)])
    out += ["## One 90-day MPC step (solve_problem as NlpMpcController calls it; robust margins 3σ, σ_D = 2 m, "
            "σ_Ḋ = 2e-6 m/s)", "",
            md_table(["profile", "band m", "solves", "median s", "max s"], mpc_rows), ""]
    # HiGHS
    sc = scen["moderate"]
    model = PredictionModel.from_reference(sc.ref, sc.profile)
    p = ControlProblem(model, DriftState(0.0, 0.0, sc.v0, sc.ref.ex, sc.ref.ey), -3900.0, 3900.0, 365 * DAY)
    lb = count_lower_bound(p)
    mr = milp_plan(p, grid_step_s=12 * 3600.0, time_limit_s=30.0)
    out += ["## Integer model (HiGHS), moderate ±3900 m, 1 year, 12 h grid, window cuts", "",
            md_table(["status", "count", "lower bound", "binaries", "dual bound", "wall s"],
                     [[mr.status.value, mr.count, lb.count, mr.n_binaries,
                       round(mr.dual_bound or float("nan"), 3), round(mr.wall_s, 3)]]), ""]
    return "\n".join(out), plans


# --------------------------------------------------------------------------------------------------
# open-loop truth verification
# --------------------------------------------------------------------------------------------------
def centred(sc: Scenario, plan: Plan) -> Plan:
    """The plan with its Δe-free pairs centred on their epochs, as the plan path executes them."""
    return replace(plan, maneuvers=targeting.centre_free_pairs(plan.maneuvers, float(sc.ini.mean.u_rad), sc.ref.u_dot))


def execute(sc: Scenario, plan: Plan, scales: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The plan's maneuvers in the truth through the one executor (analytics.targeting.execute); orbit-averaged D."""
    run = targeting.execute(sc.prop, sc.ini.y0, sc.ini.track, float(sc.ini.mean.u_rad), plan.maneuvers,
                            sc.days * DAY, None if scales is None else list(scales), sample_s=TRUTH_SAMPLE_S)
    return run.t_s, run.drift_m


def stats(t: np.ndarray, d: np.ndarray, half: float) -> tuple[float, float, float]:
    return float(np.min(d)), float(np.max(d)), float(np.sum((d > half) | (d < -half)) * TRUTH_SAMPLE_S)


def forecast_model(sc: Scenario) -> PredictionModel:
    """The planner's model for the true solar profile: mean-element D'' (reference a) and the mean-element
    model's own dḊ/da (0.48 % above Galski's Eq 13)."""
    base = PredictionModel.from_reference(sc.ref, sc.profile)
    return replace(base, gain_per_s=drift_gain_from_mean_model(sc.mp, sc.ref, sc.ini.mean.as_array()))


def truth_section(quick: bool) -> str:
    rows_nom: list[list[Any]] = []
    rows_pk: list[list[Any]] = []
    log: list[str] = []
    sat = preset("cbers")
    for name, half in SCENARIOS[: 2 if quick else 4]:
        sc = build(name, 365)
        model = forecast_model(sc)
        x0 = DriftState(0.0, 0.0, sc.v0, sc.ref.ex, sc.ref.ey)
        # ---- the plan as it is, executed open loop ----
        plan = centred(sc, solve_problem(ControlProblem(model, x0, -half, half, 365 * DAY), PlanOptions(),
                                         satellite=sat))
        ep = np.array([m.epoch_s for m in plan.maneuvers])
        da = np.array([m.delta_a_m for m in plan.maneuvers])
        wall = time.perf_counter()
        t, d = execute(sc, plan)
        truth_s = time.perf_counter() - wall
        lo, hi, out = stats(t, d, half)
        rows_nom.append([name, f"±{half:.0f}", plan.maneuver_count, plan.count_lower_bound, round(lo, 1),
                         round(hi, 1), round(out / DAY, 2), round(truth_s, 1)])
        # ---- perfect knowledge: a margin for the in-arc model error, sizes re-aimed with the true state. Round 0
        # plans on the forecast model; round 1 on D'' and dḊ/dΔa identified from round 0's truth run ----
        margin = max(MARGIN_MIN_M, MARGIN_FRACTION * half)
        model_pk, x0_pk = model, x0
        for rnd in range(2):
            pbm = ControlProblem(model_pk, x0_pk, -half, half, 365 * DAY, margins=Margins(sigma_d_m=margin / 3.0))
            plan = centred(sc, solve_problem(pbm, PlanOptions(), satellite=sat))
            lb_nominal = count_lower_bound(ControlProblem(model_pk, x0_pk, -half, half, 365 * DAY)).count
            ep = np.array([m.epoch_s for m in plan.maneuvers])
            da = np.array([m.delta_a_m for m in plan.maneuvers])
            ends = np.array([*ep[1:], 365 * DAY])
            d_end = model_pk.predict(x0_pk, plan.maneuvers, ends).d_m  # pre-burn D at each next epoch, D(T) last
            wall = time.perf_counter()
            tg = targeting.target_in_truth(sc.prop, sc.ini.y0, sc.ini.track, float(sc.ini.mean.u_rad),
                                           plan.maneuvers, d_end, 365 * DAY, (-half, half), model_pk.gain_per_s,
                                           0.5 * margin)
            scales, clear = np.array(tg.scales), list(tg.clearance_m)
            da_exec = da * scales
            shoot_s = time.perf_counter() - wall
            t, d = execute(sc, plan, scales)
            lo, hi, out = stats(t, d, half)
            rel = (da_exec - da) / np.where(da == 0.0, 1.0, da)
            log.append(f"{name} ±{half:.0f} round {rnd} ({'forecast model' if rnd == 0 else 'identified model'}): "
                       f"count {plan.maneuver_count} (bound {plan.count_lower_bound}), margin {margin:.1f} m; "
                       f"executed/planned size − 1: median {np.median(rel):+.4f}, range [{np.min(rel):+.4f}, "
                       f"{np.max(rel):+.4f}]; smallest arc clearance {np.nanmin(clear):.1f} m; truth D "
                       f"[{lo:.1f}, {hi:.1f}] m, {out / DAY:.3f} d outside; re-aiming {shoot_s:.0f} s")
            if rnd == 0:
                prof_id, d0, v0, gam, rms = targeting.identify(t, d, ep, da_exec, 366 * DAY)
                model_pk = replace(model, ddot=prof_id, gain_per_s=gam)
                x0_pk = DriftState(0.0, d0, v0, sc.ref.ex, sc.ref.ey)
                log.append(f"{name} ±{half:.0f} identification: fit rms {rms:.2f} m, dḊ/dΔa {gam:.5e} 1/s "
                           f"({gam / model.gain_per_s:.4f} x the mean-element model's)")
        rows_pk.append([name, f"±{half:.0f}", plan.status.value, plan.maneuver_count, plan.count_lower_bound,
                        lb_nominal, round(margin, 1), round(lo, 1), round(hi, 1), round(out / DAY, 4),
                        round(float(np.sum(da_exec)), 1)])
    return "\n".join([
        "## Open-loop plans in the truth simulator (1 year, full force model, NRLMSIS 2.1)", "",
        "The planner's model: D'' from the mean-element model for the true solar profile (held at the reference a), "
        "the mean-element model's dḊ/da. Each maneuver is executed by analytics.targeting.execute (the pair "
        "centred on its epoch).", "",
        "### As planned, no feedback", "",
        md_table(["profile", "band m", "count", "lower bound", "truth min D m", "truth max D m", "days outside",
                  "truth run s"], rows_nom), "",
        "Open loop over a year the small model errors (≈0.4 % in dḊ/da, density at the actual height) accumulate "
        "through every Ḋ jump: this is why trackkeeper verifies in closed loop and re-plans (nlp-mpc).", "",
        "### Perfect knowledge (true profile, true state at each burn; burn sizes re-aimed, epochs and count as "
        "planned; D'' and dḊ/dΔa identified from a first truth run)", "",
        md_table(["profile", "band m", "status", "count", "lower bound (with margin)", "lower bound (no margin)",
                  "margin m", "truth min D m", "truth max D m", "days outside", "ΣΔa executed m"], rows_pk), "",
        *[f"- {line}" for line in log], ""])


def closed_loop_scenario(law: str, profile: str, half: float, seed: int, margin_m: float = 0.0,
                         end_known: bool = False) -> Any:
    """The closed-loop year of this benchmark: Galski with Eq 12 over the arc and ripple-matched windows, the
    navigator on every 9 s fix (``analytics.scenario.Scenario``)."""
    from analytics.scenario import Scenario as Sim

    return Sim(law=law, profile=profile, deadband_m=half, days=365.0, seed=seed, ddot_mode="arc", match_ripple=True,
               nav_every_fix=True, control_margin_m=margin_m, mission_end_known=end_known)


def _closed_loop_case(args: tuple[str, str, float, int, float, bool]) -> dict[str, Any]:
    from analytics.scenario import run_scenario

    law, profile, half, seed, margin, end_known = args
    wall = time.perf_counter()
    res = run_scenario(closed_loop_scenario(law, profile, half, seed, margin, end_known))
    out = dict(res.summary)
    out["wall_s"] = time.perf_counter() - wall
    out["lowering_burns"] = sum(1 for m in res.maneuvers if m.delta_a_cmd_m < 0.0)
    a = res.series.mean_a_m
    out["net_delta_a_m"] = out["total_delta_a_m"] - float(a[-1] - a[0])  # ΣΔa less the year's change of mean a
    out["margin_m"] = margin
    return out


def _overshoot_m(r: dict[str, Any], half: float) -> float:
    return max(r["max_drift_m"] - half, -half - r["min_drift_m"], 0.0)


def _band_holding_galski(args: tuple[str, float, int, float]) -> dict[str, Any]:
    """The Galski law with its control limits moved inside the band by its own overshoot (rounded up to 50 m at
    ±3900 m, 5 m at ±100 m), moved further by the new overshoot while it still leaves the band (at most 6 runs)."""
    profile, half, seed, overshoot = args
    step = 50.0 if half >= 1000.0 else 5.0
    margin = step * math.ceil(overshoot / step)
    r: dict[str, Any] = {}
    for _ in range(6):
        if margin >= 0.5 * half:
            break
        r = _closed_loop_case(("galski", profile, half, seed, margin, False))
        if r["time_outside_band_s"] == 0.0:
            break
        margin += step * max(1, math.ceil(_overshoot_m(r, half) / step))
    return r


def closed_loop_section(quick: bool, workers: int, seeds: tuple[int, ...] = (1,)) -> str:
    """nlp-mpc vs the Galski law in the closed loop (same truth, GPS noise, navigation and seeds)."""
    from concurrent.futures import ProcessPoolExecutor

    scen = SCENARIOS[:1] if quick else SCENARIOS
    variants = (("galski", False), ("nlp-mpc", False), ("nlp-mpc", True))
    cases = [(law, name, half, seed, 0.0, end) for seed in seeds for name, half in scen for law, end in variants]
    with ProcessPoolExecutor(max_workers=workers) as ex:
        results = dict(zip(cases, ex.map(_closed_loop_case, cases), strict=True))
        outside = [(name, half, seed) for name, half in scen for seed in seeds
                   if results[("galski", name, half, seed, 0.0, False)]["time_outside_band_s"] > 0.0]
        holding = dict(zip(outside, ex.map(_band_holding_galski, [
            (n, h, sd, _overshoot_m(results[("galski", n, h, sd, 0.0, False)], h)) for n, h, sd in outside]),
            strict=True))
    rows, rows_h = [], []
    met = {k: 0 for k in ("count", "fewer", "inside", "delta_a", "net", "fuel", "end_count", "end_fewer", "end_inside",
                          "end_delta_a", "h_fewer", "h_delta_a", "h_end_delta_a", "h_n")}
    for name, half in scen:
        sc = build(name, 365)
        model = forecast_model(sc)
        lb = count_lower_bound(ControlProblem(model, DriftState(0.0, 0.0, sc.v0, sc.ref.ex, sc.ref.ey), -half, half,
                                              365 * DAY)).count
        target = max(lb + 1, math.floor(1.1 * lb))
        for seed in seeds:
            g, m, e = (results[(law, name, half, seed, 0.0, end)] for law, end in variants)
            met["count"] += m["maneuver_count"] <= target
            met["fewer"] += m["maneuver_count"] < g["maneuver_count"]
            met["inside"] += m["time_outside_band_s"] == 0.0
            met["delta_a"] += m["total_delta_a_m"] <= g["total_delta_a_m"]
            met["net"] += m["net_delta_a_m"] <= g["net_delta_a_m"]
            met["fuel"] += m["propellant_kg"] <= g["propellant_kg"]
            met["end_count"] += e["maneuver_count"] <= target
            met["end_fewer"] += e["maneuver_count"] < g["maneuver_count"]
            met["end_inside"] += e["time_outside_band_s"] == 0.0
            met["end_delta_a"] += e["total_delta_a_m"] <= g["total_delta_a_m"]
            rows.append([name, f"±{half:.0f}", seed, lb, target, g["maneuver_count"], m["maneuver_count"],
                         e["maneuver_count"], round(g["total_delta_a_m"], 1), round(m["total_delta_a_m"], 1),
                         round(e["total_delta_a_m"], 1), round(g["net_delta_a_m"], 1), round(m["net_delta_a_m"], 1),
                         round(g["propellant_kg"], 4), round(m["propellant_kg"], 4), round(e["propellant_kg"], 4),
                         f"{g['min_drift_m']:.0f} .. {g['max_drift_m']:.0f}",
                         f"{m['min_drift_m']:.0f} .. {m['max_drift_m']:.0f}",
                         f"{e['min_drift_m']:.0f} .. {e['max_drift_m']:.0f}",
                         round(g["time_outside_band_s"] / DAY, 2), round(m["time_outside_band_s"] / DAY, 2),
                         round(e["time_outside_band_s"] / DAY, 2), g["lowering_burns"],
                         m["lowering_burns"] + e["lowering_burns"], round(g["wall_s"], 0), round(m["wall_s"], 0)])
            h = holding.get((name, half, seed), g)
            if h.get("time_outside_band_s", 1.0) == 0.0:
                met["h_n"] += 1
                met["h_fewer"] += m["maneuver_count"] < h["maneuver_count"]
                met["h_delta_a"] += m["total_delta_a_m"] <= h["total_delta_a_m"]
                met["h_end_delta_a"] += e["total_delta_a_m"] <= h["total_delta_a_m"]
            rows_h.append([name, f"±{half:.0f}", seed, lb, h.get("margin_m", "–"), h.get("maneuver_count", "–"),
                           m["maneuver_count"], round(h["total_delta_a_m"], 1) if h else "–",
                           round(m["total_delta_a_m"], 1), round(e["total_delta_a_m"], 1),
                           round(h["net_delta_a_m"], 1) if h else "–", round(m["net_delta_a_m"], 1),
                           round(h["propellant_kg"], 4) if h else "–", round(m["propellant_kg"], 4),
                           f"{h['min_drift_m']:.0f} .. {h['max_drift_m']:.0f}" if h else "–",
                           round(h["time_outside_band_s"] / DAY, 2) if h else "–"])
    n = len(rows)
    seed_text = ", ".join(str(s) for s in seeds)
    return "\n".join([
        "## Closed loop: nlp-mpc vs the Galski law (1 year, truth + GPS noise + on-board navigation, "
        f"seeds {seed_text})", "",
        "Both laws run in `analytics.closed_loop.simulate` on the same truth, GPS noise (100 m + 100 m steps) and "
        "seed, with the navigator processing every 9 s fix (J2..J6 + Sun and Moon, analytics/navigator.py), and the "
        "same D̈ forecast (the mean-element model's, drag and luni-solar terms: `planner.ddot.PhysicsDdot`); Galski "
        "with Eq 12 over the coming arc and ripple-matched windows (the better of our two variants, "
        "benchmarks/results/galski_year.md). "
        "nlp-mpc re-plans every 6 h over 90 days from its own fit of the navigation D, learns dḊ/dΔa from the Ḋ "
        "jump of each executed burn (prior: the mean-element model's) and keeps the arcs after a planned burn "
        "2.5 % of the band above D_min (hysteresis). \"end known\": nlp-mpc told that the run ends at day 365 "
        "(`MpcSettings.mission_end_s`, CLI `--mission-end-known`): once the rest of the run needs at most one burn "
        "it plans to the end with a free terminal state (the band held a few hours more, the time the track takes to "
        "rise by the 2.5 % reserve), so the last burn is sized for the days left instead of a full arc. Lowering "
        "burns (Δa < 0) are corrections: with D̈ > 0 an optimal plan never lowers a. "
        "Target: count ≤ max(LB + 1, 1.1 LB).", "",
        md_table(["profile", "band m", "seed", "lower bound", "target ≤", "Galski count", "nlp-mpc count",
                  "nlp-mpc (end known) count", "Galski ΣΔa m", "nlp-mpc ΣΔa m", "nlp-mpc (end known) ΣΔa m",
                  "Galski ΣΔa − Δā m", "nlp-mpc ΣΔa − Δā m", "Galski propellant kg", "nlp-mpc propellant kg",
                  "nlp-mpc (end known) propellant kg", "Galski D range m", "nlp-mpc D range m",
                  "nlp-mpc (end known) D range m", "Galski days outside", "nlp-mpc days outside",
                  "nlp-mpc (end known) days outside", "Galski lowering burns", "nlp-mpc lowering burns (both)",
                  "Galski wall s", "nlp-mpc wall s"], rows), "",
        f"nlp-mpc against the targets, in {n} runs: count ≤ target in {met['count']}, strictly fewer burns than "
        f"Galski in {met['fewer']}, zero time outside in {met['inside']}, ΣΔa ≤ Galski's in {met['delta_a']} "
        f"(ΣΔa − Δā ≤ Galski's in {met['net']}; propellant ≤ Galski's in {met['fuel']}). With the end known: "
        f"count ≤ target in {met['end_count']}, "
        f"strictly fewer in {met['end_fewer']}, zero time outside in {met['end_inside']}, ΣΔa ≤ Galski's in "
        f"{met['end_delta_a']}.", "",
        "ΣΔa − Δā: the burns' total less the year's change of the truth's orbit-averaged a (the part of ΣΔa that "
        "made up for drag). Where the year ends inside an arc decides Δā: just after a burn a is about Δa/2 above "
        "the reference, just before one about Δa/2 below, which at ±3900 m is ±100-200 m.", "",
        "### The Galski law held inside the band", "",
        "The Galski law above leaves the band (it has no margin for its smoothing lag and the execution). Here its "
        "control limits are moved inside the band by its own overshoot (rounded up to 50 m at ±3900 m, 5 m at "
        "±100 m; further by the new overshoot while it still leaves the band, at most 6 runs): the law as an "
        "operator would set it to hold the band. Same truth, noise and seed; time outside against the full band.",
        "",
        md_table(["profile", "band m", "seed", "lower bound", "Galski margin m", "Galski count", "nlp-mpc count",
                  "Galski ΣΔa m", "nlp-mpc ΣΔa m", "nlp-mpc (end known) ΣΔa m", "Galski ΣΔa − Δā m",
                  "nlp-mpc ΣΔa − Δā m", "Galski propellant kg", "nlp-mpc propellant kg", "Galski D range m",
                  "Galski days outside"], rows_h), "",
        f"Against the band-holding Galski law ({met['h_n']} of {n} runs held the band): nlp-mpc strictly fewer "
        f"burns in {met['h_fewer']}, ΣΔa ≤ Galski's in {met['h_delta_a']} ({met['h_end_delta_a']} with the end "
        "known).", ""])


SECTIONS = ("speed", "truth", "closed-loop")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, scenarios and iterations")
    ap.add_argument("--sections", default=",".join(SECTIONS), help=f"comma-separated subset of {', '.join(SECTIONS)}")
    ap.add_argument("--workers", type=int, default=2, help="processes for the closed-loop runs")
    ap.add_argument("--seeds", default="1", help="comma-separated noise seeds of the closed-loop runs")
    ap.add_argument("--out-dir", default=str(Path(__file__).resolve().parent / "results"))
    args = ap.parse_args(argv)
    sections = [x.strip() for x in args.sections.split(",") if x.strip()]
    try:
        seeds = tuple(int(x) for x in args.seeds.split(",") if x.strip())
    except ValueError:
        ap.error(f"--seeds: {args.seeds!r} is not a comma-separated list of integers")
    if not seeds or any(not 0 <= x < 2**32 for x in seeds):
        ap.error(f"--seeds: {args.seeds!r} must hold one or more integers in [0, 2^32)")
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        ap.error(f"--sections: {', '.join(unknown)} not among {', '.join(SECTIONS)}")
    for name in sections:
        t0 = time.perf_counter()
        if name == "speed":
            body, _ = speed_section(args.quick)
        elif name == "truth":
            body = truth_section(args.quick)
        else:
            body = closed_loop_section(args.quick, args.workers, seeds)
        cmd = f"PYTHONPATH=. python -m benchmarks.planner --sections {name}" + (" --quick" if args.quick else "")
        if name == "closed-loop" and args.seeds != "1":
            cmd += f" --seeds {args.seeds}"
        head = [f"# Planner benchmarks (issue 5): {name}", "", f"Command: `{cmd}`", "",
                f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; run "
                f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}, wall {time.perf_counter() - t0:.0f} s. Times are "
                "wall-clock on a shared machine (other jobs were running).", ""]
        text = "\n".join([*head, body]) + "\n"
        print(text, flush=True)
        out = Path(args.out_dir) / f"planner_{name.replace('-', '_')}.md"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
        print(f"written {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
