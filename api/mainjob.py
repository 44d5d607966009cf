"""The README's main job (`make run`): plan a CBERS year on the moderate profile, verify it in closed
loop, compare with the Galski law, and write one HTML report."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from analytics.case import build_case, build_profile, reference_from_spec, satellite_from_spec
from analytics.registry import default_registry
from analytics.scenario import Scenario, run_scenario
from analytics.schema import RehearsalOptions
from api.report import closed_loop_section, render_report
from api.schemas import PlanRequest
from api.service import plan_local

SUMMARY_KEYS = ("maneuver_count", "total_delta_a_m", "total_dv_mps", "propellant_kg", "max_drift_m",
                "min_drift_m", "time_outside_band_s", "wall_s")


def _closed_loop(args: tuple[str, Scenario, str]) -> tuple[str, dict[str, Any], str]:
    """One closed-loop year in a worker process; returns (law, summary, path of its plot)."""
    from analytics.plots import plot_drift

    law, sc, png = args
    res = run_scenario(sc)
    plot_drift(res, png, title=f"closed loop: {law}, {sc.sat.name}, {sc.profile_name}, ±{sc.deadband_m:g} m",
               limits_m=(-sc.deadband_m, sc.deadband_m))
    return law, {k: res.summary[k] for k in SUMMARY_KEYS}, png


def run_main_job(out_dir: str | Path, request: PlanRequest | None = None,
                 echo: Callable[[str], None] = print) -> Path:
    """Plan ``request`` (default: a CBERS year on the moderate profile, ±3.9 km, strategy nlp), then run the
    nlp-mpc and Galski closed loops on the same satellite, orbit, profile and band."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    base = request or PlanRequest.model_validate({"strategy": "nlp"})
    strategy = base.strategy if base.strategy in default_registry().strategies else "kuga"
    # the main job runs the closed loops itself, below
    req = base.model_copy(update={"strategy": strategy, "rehearsal": RehearsalOptions(enabled=False)})
    sat, ref = satellite_from_spec(req.satellite)[0], reference_from_spec(req.reference)
    days, deadband_m = req.horizon_days, req.deadband.max_m
    profile = build_profile(req, span_days=days + 3.0)
    echo(f"planning {days:g} days, {sat.name}, {profile.name}, ±{deadband_m:g} m with strategy "
         f"'{strategy}' ...")
    plan = plan_local(req)
    (out / "plan.json").write_text(plan.model_dump_json(indent=2))
    laws = ["nlp-mpc" if strategy == "nlp" else "kuga", "galski"]
    initial = None  # the closed loops start where the plan does (the request's state; default on the reference)
    if req.initial_state.kind != "on_reference" or req.initial_state.drift_m:
        built = build_case(req, with_profile=False)
        initial = (built.y0, built.track)
    jobs = [(law, Scenario(law=law, profile=profile, deadband_m=deadband_m, days=days, seed=1, ddot_mode="arc",
                           satellite=sat, reference=ref, epoch=req.epoch, initial=initial),
             str(out / f"closed_loop_{law}.png")) for law in laws]
    echo(f"closed-loop verification ({', '.join(laws)}; full truth model, GPS + navigator) ...")
    with ProcessPoolExecutor(max_workers=2) as pool:
        loops = list(pool.map(_closed_loop, jobs))
    comparison = {law: s for law, s, _ in loops}
    (out / "comparison.json").write_text(json.dumps(comparison, indent=2, default=float))
    page = render_report(plan)
    section = closed_loop_section(loops, deadband_m)
    page = page.replace("</body>", section + "</body>") if "</body>" in page else page + section
    report = out / "report.html"
    report.write_text(page, encoding="utf-8")
    echo(f"plan: {plan.summary.maneuver_count} maneuvers, {plan.summary.propellant_kg:.3f} kg ({plan.status}); "
         f"open-loop truth check {plan.verification.status}: {plan.verification.message}")
    for law, s in comparison.items():
        echo(f"closed loop {law}: {s['maneuver_count']} maneuvers, {s['propellant_kg']:.3f} kg, D in "
             f"[{s['min_drift_m']:.0f}, {s['max_drift_m']:.0f}] m, {s['time_outside_band_s'] / 86400:.2f} d outside")
    echo(f"report written to {report.resolve()} ({time.perf_counter() - t0:.0f} s)")
    return report
