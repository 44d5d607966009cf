"""The Galski & Orlando year reproduced side by side (issue 4).

Runs the four variable-amplitude rows and the constant-3 m row of
../shared/reference/galski_orlando_results.csv in the closed loop (full truth model, NRLMSIS 2.1,
GPS + navigator, 3 min observations, 24 h lockout, the calibrated `cbers` preset), twice:
  * "paper": the paper's law as published (Eq 12 with D-ddot at the maneuver, the published
    smoothing windows);
  * "tk": trackkeeper's defaults (Eq 12 over the forecast arc, windows moved to whole orbits).
Then the ±3.9 km moderate case with a forecast that differs from the truth (27-day oscillation
shifted by 9 days; F10.7 scaled by 0.85) to show how the law degrades.

    .venv/bin/python -m benchmarks.galski_year [--days 365] [--workers 2] > benchmarks/results/galski_year.md
"""

from __future__ import annotations

import argparse
import csv
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

from analytics.scenario import Scenario, run_scenario

REFERENCE_CSV = Path(__file__).resolve().parents[2] / "shared" / "reference" / "galski_orlando_results.csv"


def published_rows() -> list[dict[str, str]]:
    lines = [ln for ln in REFERENCE_CSV.read_text().splitlines() if ln and not ln.startswith("#")]
    return list(csv.DictReader(lines))


def scenario_for(row: dict[str, str], variant: str, days: float) -> Scenario:
    band = float(row["d_max_m"])
    law = "galski" if row["law"] == "variable" else "constant"
    step = float(row["law"].split("_")[1].rstrip("m")) if law == "constant" else 3.0
    d_h = float(row["smoothing_D_h"]) if row["smoothing_D_h"] else None
    dd_h = float(row["smoothing_Ddot_h"]) if row["smoothing_Ddot_h"] else None
    requirement = 4000.0 if band >= 3900.0 else band  # the paper's +-4 km allowed range
    paper = variant == "paper"
    return Scenario(law=law, profile=row["profile"], deadband_m=band, requirement_m=requirement, days=days,
                    seed=1, step_m=step, smoothing_d_h=d_h, smoothing_ddot_h=dd_h,
                    ddot_mode="instant" if paper else "arc", match_ripple=not paper)


def _run(job: tuple[str, Scenario]) -> tuple[str, Scenario, dict[str, Any]]:
    label, sc = job
    t0 = time.perf_counter()
    res = run_scenario(sc)
    s = dict(res.summary)
    s["wall_s"] = time.perf_counter() - t0
    return label, sc, s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--days", type=float, default=365.0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    rows = [r for r in published_rows() if r["profile"] in ("moderate", "critical")]
    jobs: list[tuple[str, Scenario]] = []
    for r in rows:
        for variant in ("paper", "tk"):
            label = f"{r['profile']} ±{float(r['d_max_m']):g} {r['law']} [{variant}]"
            jobs.append((label, scenario_for(r, variant, args.days)))
    base = scenario_for(rows[0], "tk", args.days)
    jobs.append(("moderate ±3900 [tk], forecast: oscillation shifted 9 d", replace(base, forecast="moderate@shift=9")))
    jobs.append(("moderate ±3900 [tk], forecast: F10.7 x 0.85", replace(base, forecast="moderate@scale=0.85")))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(_run, jobs))
    wall = time.perf_counter() - t0

    pub = {(r["profile"], float(r["d_max_m"]), r["law"]): r for r in rows}
    print(f"# Galski & Orlando one-year closed loop, published vs trackkeeper ({args.days:g} days)\n")
    print("Command: `.venv/bin/python -m benchmarks.galski_year` "
          f"(total wall {wall:.0f} s on 2 workers)\n")
    print("| case | maneuvers pub / ours | total Δa m pub / ours | max Δa m pub / ours | min Δa m pub / ours "
          "| D range m (ours) | time outside band d | wall s |")
    print("|---|---|---|---|---|---|---|---|")
    for label, sc, s in results:
        key = (sc.profile, sc.deadband_m, "variable" if sc.law == "galski" else f"constant_{sc.step_m:g}m")
        p = pub.get(key) if sc.forecast is None else None

        def cell(pk: str, ours: float | None, fmt: str = ".1f", p: dict[str, str] | None = p) -> str:
            o = "–" if ours is None else format(ours, fmt)
            return f"{p[pk]} / {o}" if p else f"– / {o}"

        print(f"| {label} | {cell('maneuvers', s['maneuver_count'], 'd')} "
              f"| {cell('total_delta_a_m', s['total_delta_a_m'])} "
              f"| {cell('max_delta_a_m', s['max_delta_a_m'])} | {cell('min_delta_a_m', s['min_delta_a_m'])} "
              f"| {s['min_drift_m']:.0f} .. {s['max_drift_m']:.0f} | {s['time_outside_band_s'] / 86400:.2f} "
              f"| {s['wall_s']:.0f} |")


if __name__ == "__main__":
    main()
