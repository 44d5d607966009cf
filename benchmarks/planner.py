"""Benchmarks of the optimal planner (issue 5): solve times, counts against the proven lower bound, and the
open-loop plan executed in the Cowell truth simulator.

    PYTHONPATH=. python -m benchmarks.planner [--quick] [--skip-truth] [--out benchmarks/results/planner.md]

Sections (tables printed and written as Markdown):

1. Solve time of ``plan_optimal`` for a 1-year horizon (the four variable-amplitude scenarios of
   ``../shared/reference/galski_orlando_results.csv``: moderate/critical x ±3900/±100 m), cold (a fresh
   solver cache per request, what the CLI does) and warm (cache shared across requests), median of
   several runs; 5-year horizons; one 90-day receding-horizon (MPC) step; the HiGHS integer model.
2. Counts: maneuver_count vs count_lower_bound (proven, window greedy) and Galski & Orlando's counts.
3. Open-loop verification in the truth (TruthPropagator, full force model, NRLMSIS 2.1): each maneuver is
   executed as its two tangential burns centred on the planned epoch (t − P/4, t + P/4; Δe = 0 so any
   phase works); D is the orbit average (models.propagator.orbit_average). Two levels of knowledge:

   * *forecast model*: D'' from the mean-element model for the true solar profile (held at the reference
     a), Galski's Eq 13 gain, Ḋ0 from the mean model;
   * *perfect knowledge*: the prediction model identified from the truth itself — least squares of the
     truth's D(t) for the initial D, Ḋ, a daily piecewise-linear D'' (second-difference regularised) and
     the realised Ḋ jump of every burn — iterated (plan → truth → identify), then a safety margin equal
     to the identified model's residual error on the last run, and executed burn sizes "shot" against the
     truth so that every arc minimum lands where the plan put it (one linear correction per iteration, a
     step kept only if it reduces the violation).
"""

from __future__ import annotations

import argparse
import csv
import math
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from models import spaceweather
from models.drift import drift_rate_change_per_delta_a
from models.elements import nonsingular_arrays
from models.propagator import Burn, orbit_average
from models.reference import ReferenceOrbit, design_reference
from models.satellite import preset
from models.truth import default_truth, mean_element_model
from planner.milp import count_lower_bound, milp_plan
from planner.nlp import PlanOptions, SolverCache, plan_optimal, solve_problem
from planner.plan import Plan
from planner.prediction import (
    ControlProblem,
    DdotProfile,
    DriftState,
    Margins,
    PredictionModel,
    ddot_profile_from_mean_model,
    drift_rate_from_mean_model,
)

DAY = 86400.0
EPOCH = datetime(2001, 1, 1, tzinfo=UTC)
REFERENCE_CSV = Path(__file__).resolve().parents[2] / "shared" / "reference" / "galski_orlando_results.csv"
SCENARIOS = (("moderate", 3900.0), ("moderate", 100.0), ("critical", 3900.0), ("critical", 100.0))
GRID_STEP_S = 6 * 3600.0  # D'' forecast grid
TRUTH_SAMPLE_S = 120.0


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
def execute(sc: Scenario, epochs: np.ndarray, da_exec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Truth run with each maneuver as two equal tangential burns centred on its epoch; orbit-averaged D."""
    ref = sc.ref
    period = 2 * math.pi / ref.u_dot
    burns = []
    for t_k, da in zip(epochs, da_exec, strict=True):
        dv = ref.speed_mps * da / (2.0 * ref.a_m)
        burns += [Burn(float(t_k - period / 4), np.array([0.0, dv / 2, 0.0])),
                  Burn(float(t_k + period / 4), np.array([0.0, dv / 2, 0.0]))]
    t = np.arange(0.0, sc.days * DAY + 0.5 * TRUTH_SAMPLE_S, TRUTH_SAMPLE_S)
    states, _ = sc.prop.propagate(sc.ini.y0, t, burns)
    el = nonsingular_arrays(states)
    d = sc.ini.track.drift_m(t, orbit_average(t, el["raan"], period), orbit_average(t, el["u"], period))
    return t, d


def identify(t: np.ndarray, d: np.ndarray, epochs: np.ndarray, t_end: float,
             lam: float = 1e3) -> tuple[DdotProfile, float, float, np.ndarray, float]:
    """Least squares D(t) = d0 + v0 t + Σ c_j Φ_j(t) + Σ g_k (t − t_k)+ (daily D'' nodes, regularised)."""
    sel = slice(None, None, 15)
    tt, dd = t[sel], d[sel]
    grid = np.arange(0.0, t_end + DAY, DAY)
    cols = [np.ones_like(tt), tt / DAY]
    for j in range(grid.size):
        e = np.zeros(grid.size)
        e[j] = 1.0 / DAY**2
        cols.append(DdotProfile(grid, e).i2(tt))
    cols += [np.maximum(tt - ep, 0.0) / DAY for ep in epochs]
    a = np.column_stack(cols)
    n = grid.size
    pen = np.zeros((n - 2, a.shape[1]))
    for j in range(n - 2):
        pen[j, 2 + j:5 + j] = (1.0, -2.0, 1.0)
    x, *_ = np.linalg.lstsq(np.vstack([a, math.sqrt(lam) * pen]), np.concatenate([dd, np.zeros(n - 2)]),
                            rcond=None)
    rms = float(np.sqrt(np.mean((dd - a @ x) ** 2)))
    return DdotProfile(grid, x[2:2 + n] / DAY**2, source="identified from the truth"), x[0], x[1] / DAY, \
        x[2 + n:] / DAY, rms


def stats(t: np.ndarray, d: np.ndarray, half: float) -> tuple[float, float, float]:
    return float(np.min(d)), float(np.max(d)), float(np.sum((d > half) | (d < -half)) * TRUTH_SAMPLE_S)


def truth_section(quick: bool) -> str:
    rows_nom: list[list[Any]] = []
    rows_pk: list[list[Any]] = []
    log: list[str] = []
    sat = preset("cbers")
    for name, half in SCENARIOS:
        sc = build(name, 365)
        g_galski = drift_rate_change_per_delta_a(sc.ref)
        model = PredictionModel.from_reference(sc.ref, sc.profile)
        x0 = DriftState(0.0, 0.0, sc.v0, sc.ref.ex, sc.ref.ey)
        pb = ControlProblem(model, x0, -half, half, 365 * DAY)
        plan = solve_problem(pb, PlanOptions(), satellite=sat)
        ep = np.array([m.epoch_s for m in plan.maneuvers])
        da = np.array([m.delta_a_m for m in plan.maneuvers])
        wall = time.perf_counter()
        t, d = execute(sc, ep, da)
        truth_s = time.perf_counter() - wall
        lo, hi, out = stats(t, d, half)
        rows_nom.append([name, f"±{half:.0f}", plan.maneuver_count, plan.count_lower_bound, round(lo, 1), round(hi, 1),
                         round(out / DAY, 2), round(truth_s, 1)])
        # ---- perfect knowledge: identification iterations ----
        scales = np.ones(da.size)
        err = 0.0
        n_id = 2 if quick else 3
        for it in range(n_id):
            prof_id, d0, v0, jumps, rms = identify(t, d, ep, 366 * DAY)
            ghat = jumps / (da * scales)
            gam = float(np.median(ghat))
            model = PredictionModel(prof_id, gam, model.argp_rate_rad_s, model.ey_frozen, model.a_m, model.v_mps)
            x0 = DriftState(0.0, float(d0), float(v0), sc.ref.ex, sc.ref.ey)
            scales_prev = gam / ghat
            plan = solve_problem(ControlProblem(model, x0, -half, half, 365 * DAY), PlanOptions(), satellite=sat)
            ep = np.array([m.epoch_s for m in plan.maneuvers])
            da = np.array([m.delta_a_m for m in plan.maneuvers])
            scales = scales_prev if scales_prev.size == da.size else np.ones(da.size)
            t, d = execute(sc, ep, da * scales)
            lo, hi, out = stats(t, d, half)
            pred = model.predict(x0, list(zip(ep, da, [0.0] * da.size, [0.0] * da.size, strict=True)), t).d_m
            err = float(np.max(np.abs(d - pred)))
            log.append(f"{name} ±{half:.0f} identification {it + 1}: count {plan.maneuver_count} (bound "
                       f"{plan.count_lower_bound}), gain/Galski {gam / g_galski:.5f}, fit rms {rms:.2f} m, truth D "
                       f"[{lo:.1f}, {hi:.1f}] m, outside {out / DAY:.3f} d, max |truth − prediction| {err:.1f} m")
        # ---- margin = residual error of the identified model, then size shooting on arc minima ----
        prof_id, d0, v0, jumps, rms = identify(t, d, ep, 366 * DAY)
        ghat = jumps / (da * scales)
        gam = float(np.median(ghat))
        model = PredictionModel(prof_id, gam, model.argp_rate_rad_s, model.ey_frozen, model.a_m, model.v_mps)
        x0 = DriftState(0.0, float(d0), float(v0), sc.ref.ex, sc.ref.ey)
        margin = min(0.3 * half, max(5.0, 1.2 * err))
        pbm = ControlProblem(model, x0, -half, half, 365 * DAY, margins=Margins(sigma_d_m=margin / 3.0))
        plan = solve_problem(pbm, PlanOptions(), satellite=sat)
        lb_nominal = count_lower_bound(ControlProblem(model, x0, -half, half, 365 * DAY)).count
        ep = np.array([m.epoch_s for m in plan.maneuvers])
        da = np.array([m.delta_a_m for m in plan.maneuvers])
        scales = (gam / ghat) if ghat.size == da.size else np.ones(da.size)
        da_exec = da * scales
        tt = np.linspace(0.0, 365 * DAY, 200001)
        tr = model.predict(x0, plan.maneuvers, tt)
        ends = [*ep[1:], 365 * DAY]
        t_min = np.array([tt[(tt > a) & (tt <= b)][int(np.argmin(tr.d_m[(tt > a) & (tt <= b)]))]
                          for a, b in zip(ep, ends, strict=True)])
        d_min_plan = model.predict(x0, plan.maneuvers, t_min).d_m
        jac = np.array([[gam * (t_min[k] - ep[j]) if j <= k else 0.0 for j in range(ep.size)] for k in range(ep.size)])
        best: tuple[float, float, float, float] | None = None
        for s in range(3 if quick else 4):
            t, d = execute(sc, ep, da_exec)
            lo, hi, out = stats(t, d, half)
            viol = max(0.0, hi - half, -half - lo)
            log.append(f"{name} ±{half:.0f} margin {margin:.1f} m, shooting {s}: truth D [{lo:.1f}, {hi:.1f}] m, "
                       f"outside {out / DAY:.4f} d")
            if best is None or viol < best[0]:
                best = (viol, lo, hi, out)
            else:
                break
            if out == 0.0:
                break
            e = np.interp(t_min, t, d) - d_min_plan
            da_exec = da_exec + np.linalg.solve(jac, -e)
        assert best is not None
        rows_pk.append([name, f"±{half:.0f}", plan.maneuver_count, plan.count_lower_bound, lb_nominal,
                        round(margin, 1), round(best[1], 1), round(best[2], 1), round(best[3] / DAY, 4)])
    return "\n".join([
        "## Open-loop plans in the truth simulator (1 year, full force model, NRLMSIS 2.1)", "",
        "### Forecast model (mean-element D'' for the true profile, Galski Eq 13 gain)", "",
        md_table(["profile", "band m", "count", "lower bound", "truth min D m", "truth max D m", "days outside",
                  "truth run s"], rows_nom), "",
        "### Perfect knowledge (prediction identified from the truth; margin = its residual error; burn sizes shot "
        "against the truth)", "",
        md_table(["profile", "band m", "count", "lower bound (with margin)", "lower bound (no margin)", "margin m",
                  "truth min D m", "truth max D m", "days outside"], rows_pk), "",
        "Iteration log:", "", *[f"- {line}" for line in log], ""])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and iterations")
    ap.add_argument("--skip-truth", action="store_true", help="skip the truth-simulator section (minutes)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "planner.md"))
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    cmd = "PYTHONPATH=. python -m benchmarks.planner" + (" --quick" if args.quick else "") + (
        " --skip-truth" if args.skip_truth else "")
    head = ["# Planner benchmarks (issue 5)", "", f"Command: `{cmd}`", "",
            f"Machine: {platform.machine()}, {platform.processor() or 'cpu'}, Python {platform.python_version()}; "
            f"run {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}. Solve times are wall-clock on a shared "
            "2-core machine (other jobs were running).", ""]
    speed, _ = speed_section(args.quick)
    print(speed, flush=True)
    parts = [*head, speed]
    if not args.skip_truth:
        truth = truth_section(args.quick)
        print(truth, flush=True)
        parts.append(truth)
    parts.append(f"Total wall time {time.perf_counter() - t0:.0f} s.")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(parts) + "\n")
    print(f"written {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
