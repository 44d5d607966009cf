"""How close the optimal planner's one-year plans come to the proven minimum fuel (issue 20 item 4).

    PYTHONPATH=. python -m benchmarks.fuel_bound [--steps-h 6,1]

For the four Galski & Orlando one-year cases (moderate/critical x ±3900/±100 m; the cases, D'' forecasts and
initial states of ``benchmarks.planner``'s speed section) it prints the ``nlp`` plan's propellant, the lower and
upper bounds of ``planner.fuel_bound.propellant_bounds`` on grids of the given steps, the ratio plan/lower and
the solve times, and writes benchmarks/results/fuel_bound.md.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from benchmarks.planner import DAY, SCENARIOS, build, md_table
from models.satellite import preset
from planner.fuel_bound import propellant_bounds
from planner.nlp import SolverCache, plan_optimal

RESULTS = Path(__file__).resolve().parent / "results" / "fuel_bound.md"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps-h", default="6,1", help="bound grid steps in hours, comma separated")
    args = ap.parse_args(argv)
    steps = [float(x) * 3600.0 for x in args.steps_h.split(",")]
    wall = time.perf_counter()
    sat = preset("cbers")
    scen = {name: build(name, 365) for name in ("moderate", "critical")}
    rows = []
    for name, half in SCENARIOS:
        sc = scen[name]
        t0 = time.perf_counter()
        plan = plan_optimal(sc.ref, sc.t_grid, sc.profile.ddot_mps2, 0.0, sc.v0, (-half, half), 365 * DAY, sat,
                            cache=SolverCache())
        plan_s = time.perf_counter() - t0
        for step in steps:
            fb = propellant_bounds(sc.ref, sc.t_grid, sc.profile.ddot_mps2, 0.0, sc.v0, (-half, half), 365 * DAY,
                                   satellite=sat, grid_step_s=step)
            ratio = fb.ratio_to_lower(plan.propellant_kg)
            rows.append([name, f"±{half:.0f}", plan.status.value, plan.maneuver_count, f"{plan.propellant_kg:.7f}",
                         round(plan_s, 3), f"{step / 3600:g}", fb.status.value, fb.upper_status.value,
                         None if fb.lower_kg is None else f"{fb.lower_kg:.7f}",
                         None if fb.upper_kg is None else f"{fb.upper_kg:.7f}",
                         None if fb.gap_fraction is None else f"{1e6 * fb.gap_fraction:.2f}",
                         None if ratio is None else f"{1e6 * (ratio - 1.0):.2f}", round(fb.bulge_m, 3),
                         round(fb.solve_s, 3)])
            print(rows[-1], flush=True)
    headers = ["profile", "band m", "plan status", "count", "plan kg", "plan s", "grid h", "lower status",
               "upper status", "lower kg", "upper kg", "gap upper/lower − 1 (ppm)", "plan/lower − 1 (ppm)", "bulge m",
               "bound s"]
    table = md_table(headers, rows)
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    text = "\n".join([
        "# Fuel bound (issue 20 item 4): one-year nlp plans against the proven minimum", "",
        f"Command: `PYTHONPATH=. python -m benchmarks.fuel_bound --steps-h {args.steps_h}`", "",
        f"Machine: {platform.machine()}, Python {sys.version.split()[0]}; run {now}, wall "
        f"{time.perf_counter() - wall:.0f} s (shared machine: times are indicative).", "",
        "Cases and forecasts as benchmarks/results/planner_speed.md (D'' from the mean-element model held at the "
        "reference a, 6 h forecast grid, D0 = 0, Ḋ0 from the model, no e tolerance). `plan kg`: "
        "`plan_optimal` (strategy nlp, default options), cold cache. `lower kg`: no plan on this forecast keeps the "
        "band with less propellant (any count, any epochs); `upper kg`: a feasible grid plan, checked densely. "
        "Bound solver Clarabel via cvxpy (an LP here: no e tolerance).", "",
        table, "",
        "The lower bound is the solver's optimum less 1 ppm (planner/fuel_bound.py LOWER_DEFLATION), so a plan at "
        "the true optimum reads about +1 ppm.", "",
        "Why the plans sit at the bound: with the free terminal (the literal min-ΔV request) every burn here raises a "
        "(no e tolerance, D'' > 0), so the horizon ΔV is V/2a · (Ḋ0 + ∫D'' − Ḋ(T))/|γ| and only the final rate the "
        "band lets the last arc keep matters; both the NLP and the grid program find that arc, and the count and "
        "epochs of the earlier burns do not change the fuel. The bound is therefore tight here to its solver "
        "tolerance; it discriminates more where burns of both signs or e corrections enter (e tolerance, D'' < 0, "
        "robust margins), which these four cases do not exercise.", ""])
    RESULTS.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
