"""Closed loop in seconds (issue 18): closed-loop years of today's code side by side with a baseline revision.

Each case is the command line's closed-loop year (``trackkeeper simulate --profile P --deadband-m X
--law L --days 365 --seed S``, P moderate or critical, S from ``--seeds``: full truth, GPS + navigator at
180 s, NRLMSIS 2.1, physics D'' forecast) run in a fresh subprocess, once with this working tree and once with
the baseline revision extracted by ``git archive`` into a temporary directory (its own numba cache, kept
between runs). Each subprocess first runs a 0.2-day loop of the same law (numba cache loads, imports), then
times the year: wall and CPU seconds (``time.process_time``) of ``analytics.scenario.run_scenario``, maneuver
count, days outside the band. Runs of the two trees alternate (``--case-workers 2``: side by side) so that
the load of this shared machine hits both alike; the ratio is the baseline's CPU seconds over today's. The
nlp-mpc rows also give the count lower bound of the truth's D'' over the year and issue 18's count target
max(LB + 1, 1.1 LB).

    PYTHONPATH=. python -m benchmarks.closed_loop_speed [--baseline efbbd86] [--reps 1] [--seeds 1,2] \
        [--cases nlp3900,nlp100,galski,nlp3900c,nlp100c] [--case-workers 2] \
        [--out benchmarks/results/closed_loop_speed.md]

``--out`` rewrites the table part of the file and keeps its notes from the line "<!-- notes: ... -->" on.

Forecast-error runs (``--forecast-seeds 1,2,...``, issue 18): nlp-mpc years at ±1 km on the moderate truth with
the controller's forecast wrong by a flux scale of 0.8 or 1.2 (``moderate@scale=k``) or a 9-day phase shift of
the 27-day oscillation (``moderate@shift=9``), each seed once with the D'' ratio learning
(``MpcSettings.learn_ddot_ratio``) and once without it (``--forecast-learning on``: with it only), in this tree and
the same run (``--workers`` subprocesses at a time; ``--forecast-days`` shortens them). ``--baseline`` also takes a
directory holding the baseline tree. Reported: count, its ratio to the count lower bound of the truth's D''
(``planner.bounds``, the mean-element D'' of the truth profile at the reference a, hourly), days outside the band.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
_NOTES = "<!-- notes: from here on kept by closed_loop_speed --out -->"  # --out keeps the file from this line on

# key: (label, law, band m, target s of work, profile)
CASES: dict[str, tuple[str, str, float, float, str]] = {
    "nlp3900": ("nlp-mpc year, moderate ±3900 m", "nlp-mpc", 3900.0, 5.0, "moderate"),
    "nlp100": ("nlp-mpc year, moderate ±100 m", "nlp-mpc", 100.0, 8.0, "moderate"),
    "galski": ("Galski year, moderate ±3900 m", "galski", 3900.0, 4.0, "moderate"),
    "nlp3900c": ("nlp-mpc year, critical ±3900 m", "nlp-mpc", 3900.0, 5.0, "critical"),
    "nlp100c": ("nlp-mpc year, critical ±100 m", "nlp-mpc", 100.0, 8.0, "critical"),
}

_CHILD = r"""
import json, sys, time
from analytics.scenario import Scenario, run_scenario
law, band = sys.argv[1], float(sys.argv[2])
profile = sys.argv[3] if len(sys.argv) > 3 else "moderate"
seed = int(sys.argv[4]) if len(sys.argv) > 4 else 1
run_scenario(Scenario(law=law, profile=profile, deadband_m=band, days=0.2, seed=seed))  # warm-up
w, c = time.perf_counter(), time.process_time()
res = run_scenario(Scenario(law=law, profile=profile, deadband_m=band, days=365.0, seed=seed))
wall, cpu = time.perf_counter() - w, time.process_time() - c
s = res.summary
print("RESULT " + json.dumps({"wall_s": wall, "cpu_s": cpu, "count": s["maneuver_count"],
                              "days_outside": s["time_outside_band_s"] / 86400.0,
                              "total_delta_a_m": s["total_delta_a_m"], "max_drift_m": s["max_drift_m"],
                              "min_drift_m": s["min_drift_m"]}))
"""


FORECASTS = ("moderate@scale=0.8", "moderate@scale=1.2", "moderate@shift=9")
FORECAST_BAND_M = 1000.0

_CHILD_FORECAST = r"""
import json, sys, time
from dataclasses import replace
from analytics.closed_loop import SimulationConfig, simulate
from analytics.scenario import Scenario, build_controller, ddot_model, scenario_inputs
fc, band, seed, learn = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1"
days = float(sys.argv[5]) if len(sys.argv) > 5 else 365.0
sc = Scenario(law="nlp-mpc", profile="moderate", forecast=fc, deadband_m=band, days=days, seed=seed)
w, c = time.perf_counter(), time.process_time()
sat, ref, epoch, truth, forecast = scenario_inputs(sc)  # as run_scenario
ctl = build_controller(sc, ref, ddot_model(sc.ddot, forecast, sat, ref, epoch, sc.days))
ctl.settings = replace(ctl.settings, learn_ddot_ratio=learn)  # run_scenario's controller, learning on or off
cfg = SimulationConfig(days=sc.days, deadband_m=sc.deadband_m, navigation=sc.navigation, seed=sc.seed)
res = simulate(cfg, ctl, truth, sat, ref, epoch, forecast_profile=forecast)
s = res.summary
print("RESULT " + json.dumps({"wall_s": time.perf_counter() - w, "cpu_s": time.process_time() - c,
                              "count": s["maneuver_count"], "days_outside": s["time_outside_band_s"] / 86400.0,
                              "ratio_end": ctl.ddot_ratio, "max_drift_m": s["max_drift_m"],
                              "min_drift_m": s["min_drift_m"]}))
"""


def truth_count_bound(band_m: float, days: float = 365.0, profile: str = "moderate") -> int:
    """The proven count lower bound of the truth's D'' (the profile, the default epoch) at ±band_m over the year."""
    import numpy as np

    from analytics.scenario import DEFAULT_EPOCH, load_profile
    from models import satellite as satellite_mod
    from models.reference import design_reference
    from models.truth import default_truth, mean_element_model
    from planner.bounds import count_lower_bound
    from planner.prediction import (
        ControlProblem,
        DdotProfile,
        DriftState,
        PredictionModel,
        ddot_profile_from_mean_model,
        drift_rate_from_mean_model,
    )

    sat, ref = satellite_mod.preset("cbers"), design_reference(14, 9, 26, 10.5)
    prof = load_profile(profile, DEFAULT_EPOCH, days)
    mp, ini = mean_element_model(default_truth(sat, DEFAULT_EPOCH, prof, ref), ref)
    grid = np.arange(0.0, days * 86400.0 + 2 * 3600.0, 3600.0)
    ddot = ddot_profile_from_mean_model(mp, ini, grid, hold_reference_a=True)
    model = PredictionModel.from_reference(ref, DdotProfile(ddot.t_s, ddot.ddot_mps2, source="mean-element model"))
    x0 = DriftState(0.0, 0.0, drift_rate_from_mean_model(mp, ini), float(ini.mean.ex), float(ini.mean.ey))
    return int(count_lower_bound(ControlProblem(model, x0, -band_m, band_m, days * 86400.0)).count)


def _run_child(code: str, args: list[str], tree: Path = ROOT) -> dict[str, Any]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)
    env.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    proc = subprocess.run([sys.executable, "-c", code, *args], cwd=tree, env=env, capture_output=True, text=True)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            out: dict[str, Any] = json.loads(line[7:])
            return out
    raise RuntimeError(f"{' '.join(args)} failed:\n{proc.stderr[-3000:]}")


def forecast_runs(seeds: list[int], workers: int, both: bool = True, days: float = 365.0) -> list[str]:
    """The forecast-error table (markdown lines): learning on and off side by side per forecast and seed (``both``),
    or with learning only."""
    from concurrent.futures import ThreadPoolExecutor

    modes = (False, True) if both else (True,)
    jobs = [(fc, seed, learn) for fc in FORECASTS for seed in seeds for learn in modes]
    with ThreadPoolExecutor(max(1, workers)) as ex:
        futs = {j: ex.submit(_run_child, _CHILD_FORECAST, [j[0], str(FORECAST_BAND_M), str(j[1]), "1" if j[2]
                                                            else "0", str(days)]) for j in jobs}
        res = {j: f.result() for j, f in futs.items()}
    for j, r in res.items():
        print(f"forecast {j}: {json.dumps(r)}", file=sys.stderr, flush=True)
    bound = truth_count_bound(FORECAST_BAND_M, days)
    if not both:
        return _forecast_table_learning(res, seeds, bound, days)
    lines = [f"## Forecast-error runs (nlp-mpc, moderate truth, ±{FORECAST_BAND_M:g} m, {days:g} days)", "",
             f"Count lower bound of the truth's D'' over the {days:g} days: **{bound}** (the ratio's denominator; "
             "issue 18 target: count ≤ 1.2 × bound and 0 days outside with learning). Each cell: without → with the "
             "learnt D'' ratio (`MpcSettings.learn_ddot_ratio`), same tree, same run, same seed.", "",
             "| forecast | seed | count | count / bound | days outside | learnt ratio at the end | CPU s |",
             "|---|---|---|---|---|---|---|"]
    for fc in FORECASTS:
        for seed in seeds:
            off, on = res[(fc, seed, False)], res[(fc, seed, True)]
            lines.append(f"| {fc} | {seed} | {off['count']} → {on['count']} | {off['count'] / bound:.2f} → "
                         f"{on['count'] / bound:.2f} | {off['days_outside']:.2f} → {on['days_outside']:.2f} | "
                         f"{on['ratio_end']:.3f} | {off['cpu_s']:.0f} / {on['cpu_s']:.0f} |")
        offs = [res[(fc, s_, False)] for s_ in seeds]
        ons = [res[(fc, s_, True)] for s_ in seeds]
        lines.append(f"| {fc} | worst | {max(r['count'] for r in offs)} → {max(r['count'] for r in ons)} | "
                     f"{max(r['count'] for r in offs) / bound:.2f} → {max(r['count'] for r in ons) / bound:.2f} | "
                     f"{max(r['days_outside'] for r in offs):.2f} → {max(r['days_outside'] for r in ons):.2f} | | |")
    return [*lines, ""]


def _forecast_table_learning(res: dict[tuple[str, int, bool], dict[str, Any]], seeds: list[int],
                             bound: int, days: float) -> list[str]:
    lines = [f"## Forecast-error runs (nlp-mpc, moderate truth, ±{FORECAST_BAND_M:g} m, {days:g} days)", "",
             f"Count lower bound of the truth's D'' over the {days:g} days: **{bound}** (the ratio's denominator; "
             "issue 18 target: count ≤ 1.2 × bound and 0 days outside). With the learnt D'' ratio "
             "(`MpcSettings.learn_ddot_ratio`, the default) only.", "",
             "| forecast | seed | count | count / bound | days outside | learnt ratio at the end | CPU s |",
             "|---|---|---|---|---|---|---|"]
    for fc in FORECASTS:
        rs = [res[(fc, seed, True)] for seed in seeds]
        for seed, on in zip(seeds, rs, strict=True):
            lines.append(f"| {fc} | {seed} | {on['count']} | {on['count'] / bound:.2f} | {on['days_outside']:.2f} | "
                         f"{on['ratio_end']:.3f} | {on['cpu_s']:.0f} |")
        worst = max(r["count"] for r in rs)
        lines.append(f"| {fc} | worst | {worst} | {worst / bound:.2f} | {max(r['days_outside'] for r in rs):.2f} | "
                     f"| |")
    return [*lines, ""]


def baseline_tree(rev: str) -> Path:
    """The baseline revision's files (``git archive``), extracted once into the temporary directory (a directory
    given instead of a revision: that tree as it is)."""
    if Path(rev).is_dir():
        return Path(rev)
    full = subprocess.run(["git", "rev-parse", rev], cwd=ROOT, check=True, capture_output=True,
                          text=True).stdout.strip()
    dest = Path(tempfile.gettempdir()) / f"trackkeeper-baseline-{full[:12]}"
    if not (dest / "analytics" / "closed_loop.py").exists():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "archive", full], cwd=ROOT, check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def run_case(tree: Path, law: str, band: float, profile: str = "moderate", seed: int = 1) -> dict[str, Any]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)
    env["NUMBA_CACHE_DIR"] = str(tree / ".numba_cache") if tree != ROOT else env.get(
        "NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    proc = subprocess.run([sys.executable, "-c", _CHILD, law, str(band), profile, str(seed)], cwd=tree, env=env,
                          capture_output=True, text=True)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            out: dict[str, Any] = json.loads(line[7:])
            return out
    raise RuntimeError(f"{tree}: {law} ±{band:g} m failed:\n{proc.stderr[-3000:]}")


def _fmt(x: float) -> str:
    return f"{x:.1f}"


def _count_target(bound: int) -> int:
    """Issue 18's count target for a bound: max(LB + 1, 1.1 LB), rounded down."""
    return max(bound + 1, int(math.floor(1.1 * bound + 1e-9)))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", default="efbbd86", help="git revision of the baseline")
    ap.add_argument("--reps", type=int, default=1)
    ap.add_argument("--cases", default="nlp3900,nlp100,galski")
    ap.add_argument("--seeds", default="1", help="seeds of the cases (comma-separated)")
    ap.add_argument("--case-workers", type=int, default=1,
                    help="case runs at a time (the baseline's and today's run of a case side by side)")
    ap.add_argument("--out", default=None, help="also write the markdown here")
    ap.add_argument("--forecast-seeds", default="", help="seeds of the forecast-error runs (none: not run)")
    ap.add_argument("--workers", type=int, default=2, help="forecast-error runs at a time")
    ap.add_argument("--forecast-days", type=float, default=365.0, help="length of the forecast-error runs")
    ap.add_argument("--forecast-learning", choices=("both", "on"), default="both",
                    help="forecast-error runs without and with the D'' ratio learning, or with it only")
    args = ap.parse_args(argv)
    keys = [k.strip() for k in args.cases.split(",") if k.strip()]
    seeds = [int(x) for x in args.forecast_seeds.split(",") if x.strip()]
    case_seeds = [int(x) for x in args.seeds.split(",") if x.strip()]
    for k in keys:
        if k not in CASES:
            ap.error(f"--cases: '{k}' is not one of {', '.join(CASES)}")
    base = baseline_tree(args.baseline) if keys else ROOT  # the forecast-error runs alone need no baseline
    load0 = os.getloadavg()
    t_start = datetime.now(UTC)
    from concurrent.futures import ThreadPoolExecutor

    runs = [(k, seed) for k in keys for seed in case_seeds]
    results: dict[tuple[str, int], dict[str, list[dict[str, Any]]]] = {r: {"baseline": [], "today": []}
                                                                       for r in runs}
    jobs = []
    for rep in range(args.reps):
        for k, seed in runs:
            order = [("baseline", base), ("today", ROOT)]
            if rep % 2:
                order.reverse()
            jobs += [(k, seed, name, tree) for name, tree in order]

    def one(job: tuple[str, int, str, Path]) -> None:
        k, seed, name, tree = job
        _, law, band, _, profile = CASES[k]
        r = run_case(tree, law, band, profile, seed)
        results[(k, seed)][name].append(r)
        print(f"{k} seed {seed} {name}: {json.dumps(r)}", file=sys.stderr, flush=True)

    with ThreadPoolExecutor(max(1, args.case_workers)) as ex:
        list(ex.map(one, jobs))
    load1 = os.getloadavg()
    bounds: dict[tuple[str, float], int] = {}
    for k in keys:
        _, law, band, _, profile = CASES[k]
        if law == "nlp-mpc" and (profile, band) not in bounds:
            bounds[(profile, band)] = truth_count_bound(band, 365.0, profile)
    rows = []
    for k, seed in runs:
        label, law, band, target, profile = CASES[k]
        b, t = results[(k, seed)]["baseline"], results[(k, seed)]["today"]
        bw, bc = min(r["wall_s"] for r in b), min(r["cpu_s"] for r in b)
        tw, tc = min(r["wall_s"] for r in t), min(r["cpu_s"] for r in t)
        counts = f"{'/'.join(str(r['count']) for r in b)} → {'/'.join(str(r['count']) for r in t)}"
        outside = " → ".join("/".join(f"{r['days_outside']:.3f}" for r in rs) for rs in (b, t))
        sda = " → ".join("/".join(f"{r['total_delta_a_m']:.3f}" for r in rs) for rs in (b, t))
        same = all(rb["total_delta_a_m"] == rt["total_delta_a_m"] for rb, rt in zip(b, t, strict=True))
        lb = bounds.get((profile, band))
        lb_s = "" if lb is None else f"{lb} (≤ {_count_target(lb)})"
        rows.append(f"| {label}, seed {seed} | {_fmt(bw)} | {_fmt(bc)} | {_fmt(tw)} | {_fmt(tc)} | {bc / tc:.1f}× | "
                    f"≤ {target:g} | {counts} | {lb_s} | {outside} | {sda} | {'yes' if same else 'no'} |")
    lines = [
        "# Closed loop in seconds (issue 18)", "",
        f"Command: `PYTHONPATH=. python -m benchmarks.closed_loop_speed --baseline {args.baseline} --reps "
        f"{args.reps} --cases {','.join(keys)} --seeds {args.seeds} --case-workers {args.case_workers}` "
        f"({t_start:%Y-%m-%d %H:%M} UTC; python {platform.python_version()}, {platform.machine()}, "
        f"{os.cpu_count()} cores shared with other jobs; load average (1, 5, 15 min) "
        f"{load0[0]:.2f}, {load0[1]:.2f}, {load0[2]:.2f} at the start, {load1[0]:.2f}, {load1[1]:.2f}, "
        f"{load1[2]:.2f} at the end).", "",
        "Each case is `trackkeeper simulate --profile P --deadband-m X --law L --days 365 --seed S` "
        "(`analytics.scenario.run_scenario`), run in a fresh subprocess after a 0.2-day warm-up loop, with "
        f"the baseline `{args.baseline}` and today's tree ({args.case_workers} run(s) at a time, a case's two "
        f"trees side by side); seconds are the best of {args.reps} run(s), the ratio is baseline CPU over today's "
        "CPU; the target is today's CPU seconds (issue 18). LB: the proven count lower bound of the truth's D'' "
        "over the year (`planner.bounds`), in brackets the count target max(LB + 1, 1.1 LB). 'identical ΣΔa': the "
        "maneuver sizes summed to the last digit.", "",
        "| case | baseline wall s | baseline CPU s | today wall s | today CPU s | CPU ratio | target s | "
        "count (baseline → today) | LB (count target) | days outside (baseline → today) | ΣΔa m | identical ΣΔa |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows, "",
    ]
    if seeds:
        lines += forecast_runs(seeds, args.workers, args.forecast_learning == "both", args.forecast_days)
    text = "\n".join(lines)
    print(text)
    if args.out:
        out = Path(args.out)
        old = out.read_text() if out.exists() else ""
        keep = old.find(_NOTES)  # the hand-written notes below the table survive a re-run
        out.write_text(text + ("\n" + old[keep:] if keep >= 0 else ""))


if __name__ == "__main__":
    main()
