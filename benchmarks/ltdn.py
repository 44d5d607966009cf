"""LTDN model and laws against the Cowell truth (issue 21).

1. The year: LTDN and inclination change of a CBERS orbit over 365 days from the mean-element rates
   (models.ltdn, parabola and integrated rates) against the Cowell truth (J2..J6 + Sun + Moon, no drag).
2. Whole cycles: the optimal and conservative (ξ = 0.05) ±10 min laws (planner.ltdn_law) applied to the
   truth's initial state (inclination bias, node at the −10 min boundary), the truth propagated over the
   law's interval: the largest |ℓ|, when ℓ first leaves the band, against the law's interval; for CBERS
   and a second phased SSO (Landsat-like 14 + 9/16 rev/day, 10:00).

3. A 5-year CBERS plan (strategy kuga or nlp, ±3.9 km, moderate profile) with ``ltdn_band_min`` 10: in-plane and
   out-of-plane counts, ΔV and propellant, and the LTDN excursion in the open-loop truth (both kinds of burns in
   one Cowell run) beside the mean-element model's.

5. The out-of-plane part alone (``--sections oop``): the optimal planners' program (planner.ltdn_opt) against the
   bound (planner.ltdn_bound) and the closed-form law, CBERS and a 15 + 1/5, 13:30 SSO, 3 and 5 years (seconds).

    PYTHONPATH=. python -m benchmarks.ltdn [--sections year,cycles,plan,oop,closed] > benchmarks/results/ltdn.md
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from dataclasses import replace
from datetime import UTC, datetime

import numpy as np

from models import ltdn as L
from models.elements import NonSingular, nonsingular_arrays
from models.ephemeris import sun_position_m
from models.propagator import ForceModel, TruthPropagator
from models.reference import ReferenceOrbit, design_reference
from models.satellite import preset
from models.truth import default_truth, initial_state_on_reference
from planner import ltdn_law as LL

DAY = 86400.0
YEAR = 365.25 * DAY
EPOCH = datetime(2001, 1, 1, tzinfo=UTC)


def truth_series(prop: TruthPropagator, y0: np.ndarray, ref: ReferenceOrbit, days: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One-orbit means of the truth's RAAN and i starting at each day; the window mid-times (s)."""
    period = 2 * math.pi / ref.u_dot
    per = 61
    t = np.concatenate([d * DAY + np.linspace(0.0, period, per) for d in days])
    el = nonsingular_arrays(prop.stepper(y0).states_at(t))
    raan = el["raan"].reshape(days.size, per)[:, :-1].mean(axis=1)
    inc = el["i"].reshape(days.size, per)[:, :-1].mean(axis=1)
    return days * DAY + period / 2, raan, inc


def year_section() -> None:
    ref = design_reference(14, 9, 26, 10.5)
    ini = initial_state_on_reference(ref, EPOCH)
    prop = default_truth(preset("cbers"), EPOCH, None, ref, ForceModel(drag="none", third_body=True))
    days = np.arange(0.0, 366.0, 5.0)
    t0 = time.perf_counter()
    mid, raan, inc = truth_series(prop, ini.y0, ref, days)
    wall = time.perf_counter() - t0
    lt = np.asarray(L.ltdn_h(raan, L.jd_tt(EPOCH) + mid / DAY))
    truth = (lt - lt[0]) * 60.0
    drift = L.ltdn_drift(prop, NonSingular(*ini.mean.as_array()), span_s=365.0 * DAY)
    para = np.asarray(drift.ltdn_change_min(days * DAY))
    integ = L.integrated_ltdn_change_min(drift, days * DAY)
    print("## 1. One year of LTDN drift, CBERS (14 + 9/26, 10:30), 2001-01-01, J2..J6 + Sun + Moon, no drag\n")
    print(f"Truth: {days[-1]:.0f} days in {wall:.1f} s. Mean-element rates: {drift.to_dict()}\n")
    print("| day | truth ΔLTDN min | parabola min | integrated rates min | truth Δi deg | model Δi (i̇ t) deg |")
    print("|---|---|---|---|---|---|")
    for k in range(0, days.size, 8):
        print(f"| {days[k]:.0f} | {truth[k]:.4f} | {para[k]:.4f} | {integ[k]:.4f} | "
              f"{math.degrees(inc[k] - inc[0]):.5f} | {math.degrees(drift.i_dot_rad_per_s * days[k] * DAY):.5f} |")
    k = days.size - 1
    print(f"\nAt day {days[k]:.0f}: parabola / truth = {para[k] / truth[k]:.4f} (target within 5 %), "
          f"integrated / truth = {integ[k] / truth[k]:.4f}; Δi model / truth = "
          f"{drift.i_dot_rad_per_s * days[k] * DAY / (inc[k] - inc[0]):.4f}\n")


def cycle_state(ref: ReferenceOrbit, prop: TruthPropagator, band: float, xi: float | None
                ) -> tuple[LL.OptimalLtdnLaw | LL.ConservativeLtdnLaw, NonSingular, L.LtdnDrift]:
    jd0 = L.jd_tt(EPOCH)
    raan0 = float(L.mean_sun_right_ascension_rad(jd0)) + (ref.ltdn_h - band / 60.0) / L.HOURS_PER_RAD
    state = NonSingular(ref.a_m, ref.ex, ref.ey, ref.i_rad, raan0, 0.0)
    span = YEAR
    law: LL.OptimalLtdnLaw | LL.ConservativeLtdnLaw
    for _ in range(3):
        drift = L.ltdn_drift(prop, state, span_s=span, hold_ltdn_h=ref.ltdn_h + band / 180.0)
        if xi is None:
            law = LL.optimal_from_drift(drift, band)
            span = law.interval_s
        else:
            law = LL.conservative_from_drift(drift, band, xi)
            span = law.nominal_interval_s
        i_ss = state.i_rad + L.sun_synchronous_inclination_offset_rad(drift)
        state = NonSingular(ref.a_m, ref.ex, ref.ey, i_ss + law.bias_rad, raan0, 0.0)
    return law, state, drift


def cycle_section(name: str, ref: ReferenceOrbit, band: float) -> None:
    prop = default_truth(preset("cbers"), EPOCH, None, ref, ForceModel(drag="none", third_body=True))
    print(f"### {name}: N + P/Q = {ref.N} + {ref.P}/{ref.Q}, LTDN {ref.ltdn_h:.2f} h, "
          f"i = {math.degrees(ref.i_rad):.4f}°, band ±{band:g} min\n")
    print("| law | bias deg | Δi per cycle deg | ΔV per cycle m/s (split node burns) | interval days (law) "
          "| truth ℓ(0) min | truth apex ℓ min (day) | truth min ℓ min to the (min) interval "
          "| truth leaves the band, day | truth wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for xi in (None, 0.05):
        law, state, drift = cycle_state(ref, prop, band, xi)
        k_rad = drift.sensitivity.d_raan_dot_d_i
        # the truth's initial state: node at the -B boundary of the *mean* local time (truth.py places the node
        # on the true Sun), J2..J6 node rate tuned to give the law's ℓ1
        jd0 = L.jd_tt(EPOCH)
        s = sun_position_m(jd0)
        ltdn_true = ((state.raan_rad - math.atan2(s[1], s[0])) * L.HOURS_PER_RAD) % 24.0
        rate = (L.MEAN_SUN_RATE - drift.luni_solar.raan_dot - k_rad * drift.luni_solar.i_offset_rad
                + k_rad * law.bias_rad)
        ini = initial_state_on_reference(replace(ref, ltdn_h=ltdn_true, raan_dot=rate), EPOCH)
        if isinstance(law, LL.OptimalLtdnLaw):
            interval, label, end = law.interval_s, "optimal", law.interval_s
        else:
            interval, label, end = law.min_interval_s, f"conservative ξ={law.xi:g}", law.max_interval_s
        days = np.arange(0.0, end / DAY + 30.0, 5.0)
        t0 = time.perf_counter()
        mid, raan, _ = truth_series(prop, ini.y0, ref, days)
        wall = time.perf_counter() - t0
        ell = np.asarray(L.local_time_offset_min(L.ltdn_h(raan, jd0 + mid / DAY), ref.ltdn_h))
        start = law.start_offset_min if isinstance(law, LL.OptimalLtdnLaw) else law.optimal.start_offset_min
        apex = int(np.argmax(ell * -math.copysign(1.0, start)))
        out = np.nonzero(np.abs(ell[apex:]) > band)[0]  # leaving the band after the apex: the cycle's end
        first = f"{mid[apex + out[0]] / DAY:.0f}" if out.size else "none"
        inside = mid <= interval
        dv = sum(b.dv_mps for b in LL.split_plane_change(abs(law.delta_i_per_burn_rad), ref.a_m, 1450.0,
                                                           preset("cbers")))
        ivl = (f"{law.interval_s / DAY:.0f}" if isinstance(law, LL.OptimalLtdnLaw)
               else f"{law.min_interval_s / DAY:.0f}..{law.max_interval_s / DAY:.0f}")
        print(f"| {label} | {math.degrees(law.bias_rad):+.4f} | {math.degrees(law.delta_i_per_burn_rad):.4f} | "
              f"{dv:.2f} | {ivl} | {ell[0]:+.3f} | {ell[apex]:+.3f} ({mid[apex] / DAY:.0f}) | "
              f"{ell[inside].min():+.3f} | {first} | {wall:.0f} |")
    print()


def plan_section(years: float, strategy: str = "kuga", epoch: str | None = None) -> None:
    from analytics.plan_path import run_strategy
    from analytics.registry import default_registry
    from analytics.schema import PlanRequest

    reg = default_registry()
    body: dict[str, object] = {
        "horizon_days": years * 365.25, "strategy": strategy, "deadband": {"min_m": -3900.0, "max_m": 3900.0},
        "solar_profile": {"kind": "preset", "name": "moderate"}, "rehearsal": {"enabled": False},
        "ltdn_band_min": 10.0}
    if epoch is not None:
        body["initial_state"] = {"kind": "on_reference", "epoch": epoch}
    req = PlanRequest.model_validate(body)
    t0 = time.perf_counter()
    res = run_strategy(reg.strategies[req.strategy], reg.verifier, req)
    wall = time.perf_counter() - t0
    s = res.summary
    lt = res.ltdn
    v = res.verification
    vs = v.summary
    print(f"## 3. A {years:g}-year CBERS plan: strategy {strategy}, ±3.9 km, moderate profile, ltdn_band_min 10, "
          f"from {req.epoch:%Y-%m-%d}, truth-verified\n")
    print(f"Wall {wall:.0f} s ({', '.join(f'{k} {x:.0f} s' for k, x in res.provenance.get('timing_s', {}).items())}); "
          f"plan status {res.status}; truth verification {v.status} (in-plane and out-of-plane burns in one open-loop "
          "Cowell run).\n")
    print("| | count | ΔV m/s | propellant kg |")
    print("|---|---|---|---|")
    print(f"| in-plane | {s.in_plane_count} | {s.in_plane_dv_mps:.3f} | {s.in_plane_propellant_kg:.3f} |")
    print(f"| out-of-plane | {s.out_of_plane_count} | {s.out_of_plane_dv_mps:.3f} | "
          f"{s.out_of_plane_propellant_kg:.3f} |")
    print(f"| total | {s.maneuver_count} | {s.total_dv_mps:.3f} | {s.propellant_kg:.3f} |\n")
    for m in res.maneuvers:
        if m.kind == "out-of-plane":
            print(f"* out-of-plane {m.reference_epoch:%Y-%m-%d}: Δi {m.delta_i_deg:+.4f}°, {len(m.burns)} node burns, "
                  f"{m.total_dv_mps:.2f} m/s, {m.propellant_kg:.2f} kg ({m.reason})")
    print()
    if "ltdn_within_band" in vs:
        print("| truth (open loop) | value |")
        print("|---|---|")
        print(f"| LTDN offset min..max, min | {vs['ltdn_min_excursion_min']:+.3f} .. "
              f"{vs['ltdn_max_excursion_min']:+.3f} |")
        print(f"| days outside ±10 min | {vs['days_outside_ltdn_band']:.2f} |")
        print(f"| out-of-plane node burns executed | {vs['out_of_plane_burns']} "
              f"({vs['out_of_plane_dv_mps']:.3f} m/s) |")
        print(f"| largest node-burn distance from its node, deg | {vs['node_burn_u_error_deg_max']:.2f} |")
        print(f"| inclination start / min / max / end, deg | {vs['inclination_initial_deg']:.4f} / "
              f"{vs['inclination_min_deg']:.4f} / {vs['inclination_max_deg']:.4f} / "
              f"{vs['inclination_final_deg']:.4f} |")
        print(f"| ground track D min..max, m (band ±3900) | {vs['min_drift_m']:.0f} .. {vs['max_drift_m']:.0f} "
              f"({vs['days_outside_band']:.1f} days outside) |\n")
        print(f"Verification message: {v.message}\n")
    nbt = res.provenance.get("node_burn_targeting")
    if nbt:
        corr = nbt.get("size_corrections", [])
        print(f"In-plane burns re-targeted in the truth with the {nbt['out_of_plane_burns']} node burns "
              f"({nbt['truth_runs']} truth runs, {nbt['wall_s']:.0f} s): size corrections "
              f"{min(corr, default=0):+.4f}..{max(corr, default=0):+.4f}, truth D {nbt['truth_min_drift_m']:.0f} .. "
              f"{nbt['truth_max_drift_m']:.0f} m.\n")
        rs = nbt.get("resolve")
        if rs:
            corr = rs.get("size_corrections", [])
            print(f"That run left the band, so the strategy was solved again on the model identified from it (with the "
                  f"node burns; fit rms {rs['identified_fit_rms_m']:.1f} m, margin {rs['margin_m']:.0f} m): "
                  f"{rs['status']}, {rs['maneuvers']} in-plane maneuvers"
                  + (f", targeted with the node burns ({rs['truth_runs']} truth runs; size corrections "
                     f"{min(corr, default=0):+.4f}..{max(corr, default=0):+.4f}), truth D "
                     f"{rs['truth_min_drift_m']:.0f} .. {rs['truth_max_drift_m']:.0f} m, "
                     f"{rs['truth_time_outside_band_s'] / 86400:.2f} days outside" if "truth_runs" in rs else "")
                  + f"; {'kept' if rs['kept'] else 'not kept'} ({rs['wall_s']:.0f} s).\n")
    if lt is not None:
        print(f"LTDN block (check: {lt.check}): initial offset {lt.initial_offset_min:+.2f} min, i̇ "
              f"{lt.inclination_rate_deg_per_year:.4f}°/yr; mean-element model: largest excursion "
              f"{lt.max_excursion_min:.2f} min, {lt.days_outside_band:.1f} days outside; planning band "
              f"±{lt.law.get('planning_half_band_min', float('nan')):.3f} min (periodic margin "
              f"{lt.law.get('periodic_margin_min', float('nan')):.3f} min).\n")
        ob = lt.law.get("out_of_plane_bounds")
        fb = res.provenance.get("fuel_bound") or {}
        if ob:
            print(f"Bounds (planner.ltdn_bound, the nominal parabola over the horizon): out-of-plane Σ|Δi| ≥ "
                  f"{ob['lower_delta_i_deg']:.4f}°, ΔV ≥ {ob['lower_dv_mps']:.3f} m/s, ≥ {ob['min_maneuvers']} "
                  f"maneuver(s) (a feasible grid plan {ob['upper_delta_i_deg']:.4f}°, {ob['upper_dv_mps']:.3f} m/s)"
                  + (f"; in-plane propellant ≥ {fb['lower_kg']:.3f} kg (planner.fuel_bound)" if fb.get("lower_kg")
                     is not None else "") + ".\n")


def closed_section(years: float, law: str, navigation: bool, seed: int, reference: bool,
                   oop_strategy: str = "kuga") -> None:
    """The LTDN schedule's node burns executed in the closed loop (analytics.ltdn_plan.closed_loop_with_ltdn);
    ``oop_strategy`` kuga: the law's schedule, nlp: the optimal program's (planner.ltdn_opt)."""
    from analytics.ltdn_plan import closed_loop_with_ltdn
    from analytics.schema import PlanRequest

    req = PlanRequest.model_validate({
        "horizon_days": years * 365.25, "strategy": oop_strategy, "deadband": {"min_m": -3900.0, "max_m": 3900.0},
        "solar_profile": {"kind": "preset", "name": "moderate"}, "rehearsal": {"enabled": False},
        "ltdn_band_min": 10.0})
    def progress(f: float) -> None:
        day = f * years * 365.25
        if int(day) % 100 == 0:
            print(f"  closed loop day {day:.0f}", file=sys.stderr, flush=True)

    runs = [("with the node burns", closed_loop_with_ltdn(req, law=law, navigation=navigation, seed=seed,
                                                          progress=progress))]
    if reference:
        runs.append(("without them", closed_loop_with_ltdn(req, law=law, navigation=navigation, seed=seed,
                                                            execute_node_burns=False)))
    nav = "GPS + Kalman navigation" if navigation else "noise-free navigation"
    src = "the law (planner.ltdn_schedule)" if oop_strategy == "kuga" else "the optimal program (planner.ltdn_opt)"
    print(f"## 4. A {years:g}-year CBERS closed loop: {law} law, {nav} (seed {seed}), ±3.9 km, moderate profile, "
          f"ltdn_band_min 10, from {req.epoch:%Y-%m-%d}; out-of-plane schedule from {src}\n")
    print("| run | in-plane count | in-plane ΔV m/s | in-plane kg | out-of-plane maneuvers / node burns | "
          "out-of-plane ΔV m/s | out-of-plane kg | total ΔV m/s | total kg | truth D min..max m | days outside "
          "±3.9 km | truth LTDN min..max min | days outside ±10 min | node-burn distance from node, deg | "
          "both bands | wall s |")
    print("|" + "---|" * 16)
    for name, r in runs:
        s = r.summary
        print(f"| {name} | {s['in_plane_count']} | {s['in_plane_dv_mps']:.3f} | {s['in_plane_propellant_kg']:.3f} | "
              f"{s['out_of_plane_maneuvers'] if s['out_of_plane_burns'] else 0} / {s['out_of_plane_burns']} | "
              f"{s['out_of_plane_dv_mps']:.3f} | {s['out_of_plane_propellant_kg']:.3f} | {s['total_dv_mps']:.3f} | "
              f"{s['total_propellant_kg']:.3f} | {s['drift_min_m']:.0f} .. {s['drift_max_m']:.0f} | "
              f"{s['days_outside_ground_track_band']:.2f} | {s['ltdn_min_excursion_min']:+.2f} .. "
              f"{s['ltdn_max_excursion_min']:+.2f} | {s['days_outside_ltdn_band']:.1f} | "
              f"{s['node_burn_u_error_deg_max']:.2f} | {'yes' if s['both_bands_held'] else 'no'} | "
              f"{s['wall_s']:.0f} |")
    r = runs[0][1]
    for m in r.part.schedule.maneuvers:
        print(f"\n* out-of-plane +{m.epoch_s / 86400:.1f} d: Δi {math.degrees(m.delta_i_rad):+.4f}°, {len(m.burns)} "
              f"node burns, {m.total_dv_mps:.2f} m/s ({m.reason})")
    print(f"\nRejected / unexecuted in-plane commands: {r.summary['rejected_commands']} / "
          f"{r.summary['unexecuted_commands']}; node burns unexecuted: {r.summary['node_burns_unexecuted']}.\n")


OOP_ORBITS = (("CBERS 14 + 9/26, 10:30", {"kind": "repeat", "N": 14, "P": 9, "Q": 26, "ltdn": "10:30"}),
              ("15 + 1/5, 13:30 (tests/analytics/test_any_satellite.py)",
               {"kind": "repeat", "N": 15, "P": 1, "Q": 5, "ltdn": "13:30"}))


def oop_section(years_list: tuple[float, ...] = (3.0, 5.0)) -> None:
    """The out-of-plane part alone (analytics.ltdn_plan.ltdn_part with no in-plane burns, as a budget's): the
    optimal planners' program (strategy nlp: planner.ltdn_opt) against the bound (planner.ltdn_bound) and the
    closed-form law (strategy kuga: planner.ltdn_schedule), ±10 min from 2001-01-01, CBERS satellite."""
    from analytics.case import build_case
    from analytics.ltdn_plan import ltdn_part
    from analytics.outcome import PlanOutcome
    from analytics.schema import PlanRequest
    from planner.ltdn_opt import impulsive_dv_mps
    from planner.plan import Plan, PlanStatus

    print("## 5. Out-of-plane ΔV: the optimal program against the bound and the law\n")
    print("`ltdn_part` of a request with `ltdn_band_min` 10 from 2001-01-01 (moderate profile, CBERS satellite), no "
          "in-plane burns: strategy nlp → planner.ltdn_opt (ξ = 0.05 robust, 30-day slots, the band less the "
          "periodic margin), strategy kuga → the conservative law (planner.ltdn_schedule); the bound "
          "(planner.ltdn_bound) is the nominal parabola's over the full band. ΔV: impulsive Σ 2V sin(|Δi|/2) over "
          "the node burns (commanded, with finite-burn loss and the tangential parts, in brackets). Model check: "
          "largest |ℓ| of the plan in the mean-element model.\n")
    print("| orbit | years | i̇ °/yr | ℓ0 min | bound Σ|Δi| ° / ΔV m/s | program: maneuvers, Σ|Δi| °, ΔV m/s "
          "| program ξ = 0 | law: maneuvers, Σ|Δi| °, ΔV m/s | program / bound | law / bound | model max |ℓ| "
          "program / law, min | wall s |")
    print("|" + "---|" * 12)
    for name, ref in OOP_ORBITS:
        for years in years_list:
            row: dict[str, tuple[int, float, float, float, float]] = {}
            t0 = time.perf_counter()
            ob: dict[str, float] = {}
            i_dot = ell0 = math.nan
            for label, strategy, xi in (("program", "nlp", 0.05), ("program0", "nlp", 0.0), ("law", "kuga", 0.05)):
                req = PlanRequest.model_validate({
                    "horizon_days": years * 365.25, "strategy": strategy, "reference": ref,
                    "solar_profile": {"kind": "preset", "name": "moderate"}, "rehearsal": {"enabled": False},
                    "ltdn_band_min": 10.0, "ltdn_drift_uncertainty": xi})
                sc = build_case(req, with_profile=False)
                part = ltdn_part(req, PlanOutcome(plan=Plan(strategy=strategy, status=PlanStatus.OPTIMAL,
                                                            horizon_s=sc.horizon_s), scenario=sc), sc)
                ms = part.schedule.maneuvers
                row[label] = (len(ms), math.degrees(sum(abs(m.delta_i_rad) for m in ms)),
                              impulsive_dv_mps(part.schedule, sc.ref.a_m), sum(m.total_dv_mps for m in ms),
                              part.report.max_excursion_min)
                ob = part.report.law["out_of_plane_bounds"]
                i_dot, ell0 = part.report.inclination_rate_deg_per_year, part.report.initial_offset_min
            wall = time.perf_counter() - t0
            p, p0, lw = row["program"], row["program0"], row["law"]
            lo = ob["lower_dv_mps"]
            print(f"| {name} | {years:g} | {i_dot:+.4f} | {ell0:+.2f} | {ob['lower_delta_i_deg']:.4f} / {lo:.3f} | "
                  f"{p[0]}, {p[1]:.4f}, {p[2]:.3f} ({p[3]:.3f}) | {p0[0]}, {p0[1]:.4f}, {p0[2]:.3f} | "
                  f"{lw[0]}, {lw[1]:.4f}, {lw[2]:.3f} ({lw[3]:.3f}) | {p[2] / lo:.3f} | {lw[2] / lo:.3f} | "
                  f"{p[4]:.2f} / {lw[4]:.2f} | {wall:.0f} |")
    print()


def _highs_banner_to_stderr() -> None:
    """HiGHS prints its banner on stdout when the first solver object of a process is made (planner.ltdn_opt,
    planner.milp): make that one here with stdout sent to stderr, so the markdown stays clean."""
    import os

    import highspy

    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        highspy.Highs()  # type: ignore[no-untyped-call]
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sections", default="year,cycles,plan")
    ap.add_argument("--plan-years", type=float, default=5.0)
    ap.add_argument("--plan-strategy", default="kuga", choices=["kuga", "nlp"])
    ap.add_argument("--plan-epoch", default=None, help="ISO epoch of the on-reference initial state")
    ap.add_argument("--closed-years", type=float, default=5.0)
    ap.add_argument("--closed-law", default="nlp-mpc", choices=["nlp-mpc", "galski", "kuga"])
    ap.add_argument("--closed-noise-free", action="store_true", help="closed loop without navigation noise")
    ap.add_argument("--closed-seed", type=int, default=1)
    ap.add_argument("--closed-reference", action="store_true", help="also the loop without the node burns")
    ap.add_argument("--closed-oop", default="kuga", choices=["kuga", "nlp"],
                    help="out-of-plane schedule of the loop: kuga = the law's, nlp = the optimal program's")
    args = ap.parse_args()
    sections = set(args.sections.split(","))
    _highs_banner_to_stderr()
    t0 = time.perf_counter()
    print("# LTDN model and laws against the Cowell truth\n")
    extra = (f" --plan-years {args.plan_years:g} --plan-strategy {args.plan_strategy}"
             + (f" --plan-epoch {args.plan_epoch}" if args.plan_epoch else "")) if "plan" in sections else ""
    if "closed" in sections:
        extra += (f" --closed-years {args.closed_years:g} --closed-law {args.closed_law} --closed-seed "
                  f"{args.closed_seed}" + (" --closed-noise-free" if args.closed_noise_free else "")
                  + (" --closed-reference" if args.closed_reference else "")
                  + (f" --closed-oop {args.closed_oop}" if args.closed_oop != "kuga" else ""))
    print(f"Command: `PYTHONPATH=. python -m benchmarks.ltdn --sections {args.sections}{extra}`\n")
    print(f"Machine: {platform.machine()}, Python {sys.version.split()[0]}; run "
          f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC.\n")
    if "year" in sections:
        year_section()
    if "plan" in sections:
        plan_section(args.plan_years, args.plan_strategy, args.plan_epoch)
    if "oop" in sections:
        oop_section()
    if "closed" in sections:
        closed_section(args.closed_years, args.closed_law, not args.closed_noise_free, args.closed_seed,
                       args.closed_reference, args.closed_oop)
    if "cycles" not in sections:
        print(f"Wall {time.perf_counter() - t0:.0f} s.")
        return
    print("## 2. Whole ±10 min cycles in the truth (J2..J6 + Sun + Moon, no drag; CBERS satellite)\n")
    print("The truth starts on the −10 min boundary of the mean local time, inclination biased by the law "
          "(its J2..J6 node rate tuned to the law's ℓ1 by models.truth.initial_state_on_reference); laws with "
          "i̇ averaged over their own cycle at the cycle's mean local time (+B/3). 'leaves the band': first 5-day "
          "sample after the apex with |ℓ| > 10 min (the cycle's end in the truth).\n")
    cycle_section("CBERS", design_reference(14, 9, 26, 10.5), 10.0)
    cycle_section("Landsat-like", design_reference(14, 9, 16, 10.0), 10.0)
    print(f"Wall {time.perf_counter() - t0:.0f} s.")


if __name__ == "__main__":
    main()
