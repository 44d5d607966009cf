"""Propagation speed and accuracy (issue 2, section 4).

One year of the CBERS reference state (2001-01-01, `moderate` profile) in
  * the Cowell truth model with the full force model (J2..J6, NRLMSIS 2.1 drag, Sun + Moon), default
    tolerances (rtol 1e-10, atol 1e-4), and
  * the mean-element model (models/mean_elements.py),
each compared with a tighter-tolerance truth reference run (rtol 1e-12, atol 1e-7) on the same
density table: differences of the orbit-averaged mean a and of Galski's D (orbit-averaged RAAN and
u) after 30 days and one year. The truth model runs with both integrators (``cyrk``, the default:
CyRK's compiled DOP853; ``dop853``: scipy's, stepped from Python), timed alternately in this process.
Targets (this 2-core machine): truth year <= 60 s (aim <= 10 s), mean-element year <= 0.5 s.

    PYTHONPATH=. python -m benchmarks.propagation

Prints Markdown tables and writes them to benchmarks/results/propagation.md.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import numpy as np

from models import spaceweather
from models.propagator import ForceModel, TruthPropagator
from models.reference import design_reference
from models.satellite import preset
from models.truth import NaturalRun, default_truth, initial_state_on_reference, mean_element_model, natural_run

EPOCH = datetime(2001, 1, 1, tzinfo=UTC)
DAYS = 365
DAY_S = 86400.0
SAMPLE_S = 120.0  # s, sampling of the truth series for orbit averaging (44 samples per orbit)
CHECK_DAYS = (30, DAYS)
DEFAULT_TOL = (1e-10, 1e-4)  # rtol, atol (m, m/s)
TIGHT_TOL = (1e-12, 1e-7)
TRUTH_TARGET_S, TRUTH_AIM_S, MEAN_TARGET_S = 60.0, 10.0, 0.5
RESULTS = Path(__file__).parent / "results" / "propagation.md"


def _at(run_t: np.ndarray, series: np.ndarray, day: float) -> float:
    k = int(np.argmin(np.abs(run_t - day * DAY_S)))
    return float(series[k])


def _versions() -> str:
    names = ("numpy", "scipy", "numba", "pymsis")
    return ", ".join(f"{n} {metadata.version(n)}" for n in names) + f", Python {platform.python_version()}"


def main() -> None:
    lines: list[str] = []

    def emit(s: str = "") -> None:
        print(s, flush=True)
        lines.append(s)

    load0 = os.getloadavg()[0]  # timings are sensitive to other work on the machine
    ref = design_reference(14, 9, 26, 10.5)
    sat = preset("cbers")
    prof = spaceweather.preset("moderate", start=EPOCH, days=DAYS + 2)
    fm = ForceModel(zonal_degree=6, drag="msis", third_body=True, srp=False)
    t_build = time.perf_counter()
    prop = default_truth(sat, EPOCH, prof, ref, fm)
    t_build = time.perf_counter() - t_build
    tight = TruthPropagator(fm, sat, EPOCH, density=prop.density, rtol=TIGHT_TOL[0], atol=TIGHT_TOL[1])
    scipy_prop = TruthPropagator(fm, sat, EPOCH, density=prop.density, integrator="dop853")
    ini = initial_state_on_reference(ref, EPOCH)  # also compiles / loads the numba kernels
    t_end = np.array([DAYS * DAY_S])

    # --- truth: integration only (state at the end of the year), alternating runs ------------------
    truth_walls, truth_steps, scipy_walls, scipy_steps = [], 0, [], 0
    prop.stepper(ini.y0).states_at(np.array([DAY_S]))  # warm: CyRK's compiled callback
    for _ in range(3):
        st = prop.stepper(ini.y0)
        t0 = time.perf_counter()
        y_end = st.states_at(t_end)[0]
        truth_walls.append(time.perf_counter() - t0)
        truth_steps = st.n_steps
        if len(scipy_walls) < 2:
            st = scipy_prop.stepper(ini.y0)
            t0 = time.perf_counter()
            y_end_scipy = st.states_at(t_end)[0]
            scipy_walls.append(time.perf_counter() - t0)
            scipy_steps = st.n_steps
    st = tight.stepper(ini.y0)
    t0 = time.perf_counter()
    y_end_tight = st.states_at(t_end)[0]
    tight_wall, tight_steps = time.perf_counter() - t0, st.n_steps

    # --- truth series (sampled, orbit-averaged): default and tight --------------------------------
    # one day beyond the year, so the orbit-averaging window at day 365 is centred, not one-sided
    t0 = time.perf_counter()
    run: NaturalRun = natural_run(prop, ref, DAYS + 1, sample_s=SAMPLE_S)
    run_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    scipy_run: NaturalRun = natural_run(scipy_prop, ref, DAYS + 1, sample_s=SAMPLE_S)
    scipy_run_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref_run: NaturalRun = natural_run(tight, ref, DAYS + 1, sample_s=SAMPLE_S)
    ref_run_wall = time.perf_counter() - t0
    # value at t = 0 from the first centred window (t = T/2; D and mean a change by < 0.1 m in that time)
    k_half = int(np.searchsorted(run.t_s, 0.5 * 2 * np.pi / ref.u_dot))

    # --- mean-element model: median of 3 -----------------------------------------------------------
    t0 = time.perf_counter()
    mp, mini = mean_element_model(prop, ref)
    mean_build = time.perf_counter() - t0
    t_days = np.arange(DAYS + 1) * DAY_S
    x0 = np.array(mini.mean.as_array())
    mean_walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        xm = mp.propagate(x0, t_days)
        mean_walls.append(time.perf_counter() - t0)
    mean_wall = statistics.median(mean_walls)
    mean_d = mini.track.drift_m(t_days, xm[:, 4], xm[:, 5])

    # position difference, same state of the same run
    pos_30 = prop.stepper(ini.y0).states_at(np.array([30 * DAY_S]))[0]
    pos_30_scipy = scipy_prop.stepper(ini.y0).states_at(np.array([30 * DAY_S]))[0]
    pos_30_tight = tight.stepper(ini.y0).states_at(np.array([30 * DAY_S]))[0]
    dpos = {30: float(np.linalg.norm(pos_30[:3] - pos_30_tight[:3])),
            DAYS: float(np.linalg.norm(y_end[:3] - y_end_tight[:3]))}
    dpos_scipy = {30: float(np.linalg.norm(pos_30_scipy[:3] - pos_30_tight[:3])),
                  DAYS: float(np.linalg.norm(y_end_scipy[:3] - y_end_tight[:3]))}

    emit("# Propagation benchmark (issue 2, section 4)")
    emit()
    emit(f"Command: `PYTHONPATH=. python -m benchmarks.propagation` "
         f"({datetime.now(UTC):%Y-%m-%d %H:%M} UTC, {platform.node() or 'this machine'}, "
         f"2 cores, 1-minute load average before the run {load0:.2f}, after {os.getloadavg()[0]:.2f}; {_versions()})")
    emit()
    emit(f"Case: CBERS preset (B = {sat.ballistic_m2_per_kg:.4f} m^2/kg), reference state N/P/Q = 14/9/26, "
         f"LTDN 10:30, epoch {EPOCH:%Y-%m-%d}, `moderate` profile, {DAYS} days. "
         f"Truth force model: {fm.describe()} (density table {prop.density.logrho.shape[0]} days x "
         f"{prop.density.logrho.shape[1]} u x {prop.density.logrho.shape[2]} altitudes, built in "
         f"{t_build:.2f} s, not included below). Reference: the same truth model at rtol {TIGHT_TOL[0]:g}, "
         f"atol {TIGHT_TOL[1]:g} (default rtol {DEFAULT_TOL[0]:g}, atol {DEFAULT_TOL[1]:g}). "
         f"Mean a and D are orbit-averaged from samples every {SAMPLE_S:.0f} s. Truth integrator: cyrk (CyRK's "
         f"compiled DOP853, the default) unless the row says scipy dop853 (scipy's DOP853 stepped from Python, the "
         f"same method); the reference is cyrk at the tight tolerances.")
    emit()
    emit("The machine (2 cores) was shared with other engineers' jobs: the two integrators' year runs alternate in "
         "this one process, so their ratio is meaningful even where the absolute times are inflated.")
    emit()
    emit("## Speed")
    emit()
    emit("| run | wall s | integrator steps | target | status |")
    emit("|---|---|---|---|---|")
    truth_best = min(truth_walls)
    status = ("meets aim" if truth_best <= TRUTH_AIM_S else "meets target") if truth_best <= TRUTH_TARGET_S \
        else "MISSES target"
    emit(f"| truth year, integration only (runs: {', '.join(f'{w:.2f}' for w in truth_walls)}) | "
         f"{truth_best:.2f} | {truth_steps} | <= {TRUTH_TARGET_S:.0f} s (aim <= {TRUTH_AIM_S:.0f} s) | {status} |")
    emit(f"| truth year, scipy dop853, integration only (runs: {', '.join(f'{w:.2f}' for w in scipy_walls)}) | "
         f"{min(scipy_walls):.2f} | {scipy_steps} | | cyrk {min(scipy_walls) / truth_best:.1f}x faster |")
    emit(f"| truth {DAYS + 1} days, {SAMPLE_S:.0f} s sampling + initial state + orbit averaging (natural_run) | "
         f"{run_wall:.2f} | {run.steps} | | |")
    emit(f"| truth {DAYS + 1} days, scipy dop853, natural_run | {scipy_run_wall:.2f} | {scipy_run.steps} | | |")
    emit(f"| tight reference year, integration only | {tight_wall:.2f} | {tight_steps} | | |")
    emit(f"| tight reference {DAYS + 1} days, natural_run | {ref_run_wall:.2f} | {ref_run.steps} | | |")
    mstatus = "meets target" if mean_wall <= MEAN_TARGET_S else "MISSES target"
    emit(f"| mean-element year, daily output (median of 3: {', '.join(f'{w:.3f}' for w in mean_walls)}) | "
         f"{mean_wall:.3f} | - | <= {MEAN_TARGET_S} s | {mstatus} |")
    emit(f"| mean-element model set-up (initial state + radius profile) | {mean_build:.3f} | - | | |")
    emit()
    emit("## Accuracy against the tight-tolerance truth reference")
    emit()
    emit("Differences are (run - reference). `change of mean a` is counted from each model's own t = 0 value: "
         "the mean-element a is a Brouwer-type mean a, the truth's the orbit-averaged osculating a, and the two "
         "differ by a constant O(J2^2) offset (below). D is compared as is: both start on the reference "
         "(D(0) = 0).")
    emit()
    emit("| model | day | ref change of mean a m | ref D m | diff change of mean a m | diff D m | diff position m |")
    emit("|---|---|---|---|---|---|---|")
    a0_ref = float(ref_run.mean_a_m[k_half])
    a0_run = float(run.mean_a_m[k_half])
    for label, r, dp in (("truth cyrk", run, dpos), ("truth scipy dop853", scipy_run, dpos_scipy)):
        a0_r = float(r.mean_a_m[k_half])
        for day in CHECK_DAYS:
            da_ref = _at(ref_run.t_s, ref_run.mean_a_m, day) - a0_ref
            d_ref = _at(ref_run.t_s, ref_run.drift_m, day)
            dda = (_at(r.t_s, r.mean_a_m, day) - a0_r) - da_ref
            dd = _at(r.t_s, r.drift_m, day) - d_ref
            emit(f"| {label}, default tolerances | {day} | {da_ref:.2f} | {d_ref:.1f} | {dda:+.4f} | {dd:+.3f} | "
                 f"{dp[day]:.1f} |")
    for day in CHECK_DAYS:
        da_ref = _at(ref_run.t_s, ref_run.mean_a_m, day) - a0_ref
        d_ref = _at(ref_run.t_s, ref_run.drift_m, day)
        dda = float(xm[day, 0] - xm[0, 0]) - da_ref
        dd = float(mean_d[day]) - d_ref
        emit(f"| mean-element | {day} | {da_ref:.2f} | {d_ref:.1f} | {dda:+.2f} | {dd:+.1f} "
             f"({100 * dd / abs(d_ref):+.2f} %) | - |")
    emit()
    emit("## Mean-element vs truth (default tolerances), 30 days")
    emit()
    emit("Issue 2, section 3: within 2 % of the drift accumulated.")
    emit()
    emit("| quantity | truth | mean-element | mean - truth | % of truth |")
    emit("|---|---|---|---|---|")
    d30_truth = _at(run.t_s, run.drift_m, 30)
    da30_truth = _at(run.t_s, run.mean_a_m, 30) - a0_run
    da30_mean = float(xm[30, 0] - xm[0, 0])
    emit(f"| change of mean a after 30 d (m) | {da30_truth:.2f} | {da30_mean:.2f} | {da30_mean - da30_truth:+.2f} | "
         f"{100 * (da30_mean - da30_truth) / abs(da30_truth):+.2f} % |")
    emit(f"| D after 30 d (m) | {d30_truth:.1f} | {mean_d[30]:.1f} | {mean_d[30] - d30_truth:+.1f} | "
         f"{100 * (mean_d[30] - d30_truth) / abs(d30_truth):+.2f} % |")
    emit()
    emit(f"Values at t = 0: truth mean a {a0_run:.2f} m and D {run.drift_m[k_half]:+.2f} m (first centred "
         f"averaging window, t = {run.t_s[k_half]:.0f} s; the one-sided window at t = 0 itself gives "
         f"D = {run.drift_m[0]:+.1f} m); mean-element a {xm[0, 0]:.2f} m (the reference's), D {mean_d[0]:.2f} m. "
         f"Offset of the two mean a's: {a0_run - xm[0, 0]:+.2f} m. One-year change of mean a in the tight "
         f"truth: {float(ref_run.mean_a_m[int(np.searchsorted(ref_run.t_s, DAYS * DAY_S))]) - a0_ref:.1f} m "
         f"(calibration target -2092.4 m).")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text("\n".join(lines) + "\n")
    print(f"\nwritten to {RESULTS}")


if __name__ == "__main__":
    main()
