"""Fuel-budget benchmark (issue 7): Monte Carlo speed on Dask with 1 and 2 worker processes, and the
accuracy of the fast model (analytics/fast_model.py) against the closed-loop truth simulator.

    PYTHONPATH=. python -m benchmarks.budget [--quick] [--fan out/budget_fan.png] > benchmarks/results/budget.md

Targets: 1000 one-year samples <= 5 min on this 2-core machine (aim <= 60 s); speed-up from 1 to 2
workers reported; the fast model within a few per cent of the closed loop in propellant.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from typing import Any

import numpy as np

from analytics import budget as B
from analytics import compare as C
from analytics import fast_model as F
from analytics.cli_support import dask_client
from analytics.scenario import load_profile

SPEED_CASES = [
    # label, BudgetSpec overrides
    ("1000 x 1 year, ±3.9 km (target case)", {"years": 1.0, "samples": 1000, "deadband_m": 3900.0}),
    ("1000 x 1 year, ±100 m", {"years": 1.0, "samples": 1000, "deadband_m": 100.0}),
    ("200 x 5 years, ±3.9 km (`trackkeeper budget` default)", {"years": 5.0, "samples": 200, "deadband_m": 3900.0}),
    ("5000 x 1 year, ±100 m", {"years": 1.0, "samples": 5000, "deadband_m": 100.0}),
]


def _spec(**kw: Any) -> B.BudgetSpec:
    base: dict[str, Any] = {"seed": 1, "strategy": "galski", "profile": "celestrak"}
    base.update(kw)
    return B.BudgetSpec(**base)


def cpu_probe(n: int = 15_000_000) -> float:
    """A pure-Python CPU burn (returns its process time): how much parallelism the machine gives now."""
    t = time.process_time()
    x = 0
    for i in range(n):
        x += i * i
    return time.process_time() - t


def speed(quick: bool) -> tuple[list[dict[str, Any]], dict[int, float], B.BudgetResult | None]:
    cases = SPEED_CASES[:1] if quick else SPEED_CASES
    B.load_budget_profile(_spec(years=1.0))  # driver-side caches (CelesTrak parse) warm for every case
    B.forecast_error_model()
    results: dict[tuple[int, int], B.BudgetResult] = {}
    walls: dict[tuple[int, int], float] = {}
    cpus: dict[tuple[int, int], float] = {}
    loads: dict[tuple[int, int], float] = {}
    starts: dict[int, float] = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        with dask_client(n_workers=workers) as client:
            B.run_budget(_spec(years=0.05, samples=2), client=client)  # imports + numba cache in every worker
            starts[workers] = time.perf_counter() - t0
            t1 = time.perf_counter()
            client.gather([client.submit(cpu_probe, pure=False) for _ in range(4)])
            starts[10 + workers] = time.perf_counter() - t1
            for k, (_, kw) in enumerate(cases):
                c0 = sum(client.run(time.process_time).values())
                t1 = time.perf_counter()
                results[(k, workers)] = B.run_budget(_spec(**kw), client=client)
                walls[(k, workers)] = time.perf_counter() - t1
                cpus[(k, workers)] = sum(client.run(time.process_time).values()) - c0
                loads[(k, workers)] = os.getloadavg()[0]
    rows = []
    five_year = None
    for k, (label, kw) in enumerate(cases):
        r1, r2 = results[(k, 1)], results[(k, 2)]
        same = all(np.array_equal(r1.samples[key], r2.samples[key]) for key in r1.samples)
        d = r2.to_dict()
        rows.append({"case": label, "w1": walls[(k, 1)], "w2": walls[(k, 2)], "identical": same,
                     "cpu1": cpus[(k, 1)], "cpu2": cpus[(k, 2)], "load1": loads[(k, 1)], "load2": loads[(k, 2)],
                     "p": d["propellant_kg"], "dv": d["dv_mps"], "n": d["maneuvers"], "grid": r2.ln_scales.size})
        if kw["years"] == 5.0:
            five_year = r2
    return rows, starts, five_year


VALIDATION = [
    # profile, dead-band, law
    ("moderate", 3900.0, "galski"),
    ("moderate", 100.0, "galski"),
    ("moderate", 3900.0, "kuga"),
    ("moderate", 100.0, "kuga"),
    ("moderate", 100.0, "constant"),
    ("critical", 3900.0, "galski"),
    ("critical", 100.0, "galski"),
    ("2014", 3900.0, "galski"),
]
NOISE_SEEDS = (1, 2, 3, 4)


def _fast_spec(profile: str, band: float, law: str, days: float, **kw: Any) -> B.BudgetSpec:
    truth = load_profile(profile, None, days)  # the closed loop's epoch: the profile's first day (C.Cell.scenario)
    prof: Any = truth if profile.isdigit() else profile
    return B.BudgetSpec(years=days * 86400.0 / B.JULIAN_YEAR_S, samples=kw.pop("samples", 1), seed=1,
                        start=truth.start, profile=prof, deadband_m=band, strategy=law, **kw)


def closed_loop_task(cell: C.Cell) -> dict[str, Any]:
    """One closed-loop run: its summary and the executed burns (epoch, propellant)."""
    from analytics.scenario import run_scenario

    t0 = time.perf_counter()
    res = run_scenario(cell.scenario())
    s = res.summary
    return {"maneuver_count": int(s["maneuver_count"]), "total_delta_a_m": float(s["total_delta_a_m"]),
            "total_dv_mps": float(s["total_dv_mps"]), "propellant_kg": float(s["propellant_kg"]),
            "time_outside_band_s": float(s["time_outside_band_s"]), "wall_s": time.perf_counter() - t0,
            "t_s": np.array([m.t_exec_s for m in res.maneuvers]),
            "propellant_per_burn_kg": np.array([m.propellant_kg for m in res.maneuvers])}


def steady_rate_kg_per_year(t_s: np.ndarray, dm_kg: np.ndarray) -> float:
    """Propellant per year between the first and the last burn (burns 2..N over t_N - t_1): free of the
    phase of the cycle at the ends of the year."""
    if t_s.size < 2:
        return math.nan
    return float(np.sum(dm_kg[1:]) / (t_s[-1] - t_s[0]) * B.JULIAN_YEAR_S)


def accuracy(quick: bool) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    days = 365.0
    cases = VALIDATION[:1] if quick else VALIDATION
    strategy = {"galski": "galski", "kuga": "kuga", "constant": "constant-amplitude"}
    cells = [C.Cell(p, b, strategy[law], days, 1) for p, b, law in cases]
    noise_cells = [] if quick else [C.Cell("moderate", 100.0, "galski", days, s) for s in NOISE_SEEDS]
    with dask_client(n_workers=2) as client:
        t0 = time.perf_counter()
        cl_all = client.gather([client.submit(closed_loop_task, c, pure=False) for c in cells + noise_cells])
        wall_cl = time.perf_counter() - t0
        out = []
        for (p, b, law), cl in zip(cases, cl_all[:len(cells)], strict=True):
            spec = _fast_spec(p, b, law, days, solar_uncertainty=False)
            prof = B.load_budget_profile(spec)
            basis = B.build_basis(spec, prof, np.array([0.0]))
            t1 = time.perf_counter()
            run = F.simulate_fast(basis, B.control_for(spec, noise=False), spec.horizon_s)
            fast_ms = 1e3 * (time.perf_counter() - t1)
            out.append({"case": f"{p} ±{b:g} m, {law}", "cl": cl, "fast": run, "fast_ms": fast_ms})
        noise: dict[str, Any] = {}
        if noise_cells:
            spec = _fast_spec("moderate", 100.0, "galski", days, solar_uncertainty=False, magnitude_error_pct=0.0,
                              samples=200)
            mc = B.run_budget(spec, client=client).to_dict()
            noise = {"cl": cl_all[len(cells):], "mc": mc}
    return out, {"wall_closed_loop_s": wall_cl, **noise}


# issue 20: every strategy's fast model against closed-loop truth runs of the same law: the four Galski & Orlando
# cases and two real CelesTrak years (2014 near the cycle-24 maximum, 2019 at the minimum) at +-3.9 km
ACCURACY_CELLS = ([(p, 3900.0, law) for law in ("nlp-mpc", "galski", "kuga")
                   for p in ("moderate", "critical", "2014", "2019")]
                  + [(p, 100.0, law) for law in ("nlp-mpc", "galski", "kuga") for p in ("moderate", "critical")]
                  + [("moderate", 100.0, "constant-amplitude")])
FAST_LAW = {"constant-amplitude": "constant"}


def _closed_loop_row(cell: tuple[str, float, str]) -> dict[str, Any]:
    prof, band, law = cell
    r = closed_loop_task(C.Cell(prof, band, law, 365.0, 1))
    return {"profile": prof, "deadband_m": band, "law": law, **r, "t_s": [float(x) for x in r["t_s"]],
            "propellant_per_burn_kg": [float(x) for x in r["propellant_per_burn_kg"]]}


def accuracy_all(cache: str | None) -> list[dict[str, Any]]:
    """Closed-loop rows (from ``cache``, a JSONL of ``_closed_loop_row`` results, when given and present; else run
    on 2 workers and written there) against the fast model's nominal run of the same law."""
    import json

    rows: list[dict[str, Any]] = []
    if cache and os.path.exists(cache):
        with open(cache) as fh:
            rows = [json.loads(line) for line in fh if line.strip()]
    have = {(r["profile"], r["deadband_m"], r["law"]) for r in rows}
    todo = [c for c in ACCURACY_CELLS if c not in have]
    if todo:
        with dask_client(n_workers=2) as client:
            new = client.gather([client.submit(_closed_loop_row, c, pure=False) for c in todo])
        rows += new
        if cache:
            with open(cache, "a") as fh:
                for r in new:
                    fh.write(json.dumps(r) + "\n")
    bases: dict[str, F.DriftBasis] = {}
    out = []
    for r in sorted(rows, key=lambda x: ACCURACY_CELLS.index((x["profile"], x["deadband_m"], x["law"]))
                    if (x["profile"], x["deadband_m"], x["law"]) in ACCURACY_CELLS else 99):
        law = FAST_LAW.get(r["law"], r["law"])
        spec = _fast_spec(r["profile"], r["deadband_m"], law, 365.0, solar_uncertainty=False, geomagnetic_storms=False)
        if r["profile"] not in bases:
            bases[r["profile"]] = B.build_basis(spec, B.load_budget_profile(spec), np.array([0.0]))
        t1 = time.perf_counter()
        run = F.simulate_fast(bases[r["profile"]], B.control_for(spec, noise=False), spec.horizon_s)
        out.append({"cl": r, "fast": run, "fast_ms": 1e3 * (time.perf_counter() - t1),
                    "steady_cl": steady_rate_kg_per_year(np.array(r["t_s"]), np.array(r["propellant_per_burn_kg"])),
                    "steady_fast": steady_rate_kg_per_year(run.t_s, run.propellant_kg)})
    return out


def print_accuracy_all(rows: list[dict[str, Any]]) -> None:
    print("## Fast model vs closed-loop truth, every strategy (issue 20)\n")
    print("Closed loop: `analytics.scenario.run_scenario` (Cowell truth J2..J6 + NRLMSIS 2.1 + Sun/Moon, GPS + Kalman "
          "navigator, seed 1, 365 days from 2001-01-01; `2014`/`2019`: CelesTrak observed years from 1 January), "
          "the law's own closed-loop controller (nlp-mpc: the receding-horizon NLP, planner/mpc.py). Fast model: the "
          "nominal run (no Monte Carlo draws) of the same law (analytics/fast_model.py; nlp-mpc: its stand-in, the "
          "minimum-fuel arc with nlp-mpc's reserves and 90-day horizon); forecast = truth profile in both. "
          "Differences: fast - closed loop. Steady rate = propellant of burns 2..N over t_N - t_1 (free of where the "
          "cycle stands on day 365).\n")
    print("| case | law | maneuvers CL / fast | propellant kg CL / fast | diff | steady kg/yr CL / fast (diff) | "
          "days outside CL / fast | CL wall s | fast ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        cl, f = r["cl"], r["fast"]
        diff = f.total_propellant_kg / cl["propellant_kg"] - 1.0
        sc, sf = r["steady_cl"], r["steady_fast"]
        print(f"| {cl['profile']} ±{cl['deadband_m']:g} m | {cl['law']} | {cl['maneuver_count']} / "
              f"{f.maneuver_count} | {cl['propellant_kg']:.4f} / {f.total_propellant_kg:.4f} | {100 * diff:+.2f} % | "
              f"{sc:.4f} / {sf:.4f} ({100 * (sf / sc - 1):+.2f} %) | {cl['time_outside_band_s'] / 86400:.2f} / "
              f"{f.time_outside_band_s / 86400:.2f} | {cl['wall_s']:.0f} | {r['fast_ms']:.0f} |")
    big = [r for r in rows if r["cl"]["deadband_m"] == 3900.0]
    for law in sorted({r["cl"]["law"] for r in big}):
        sel = [r for r in big if r["cl"]["law"] == law]
        d = [100 * (r["fast"].total_propellant_kg / r["cl"]["propellant_kg"] - 1) for r in sel]
        n = [r["fast"].maneuver_count - r["cl"]["maneuver_count"] for r in sel]
        print(f"\n{law} at ±3.9 km: propellant within {max(map(abs, d)):.2f} % (target 3 %: "
              f"{'met' if max(map(abs, d)) <= 3 else 'NOT met'}), count within ±{max(map(abs, n))} (target ±1: "
              f"{'met' if max(map(abs, n)) <= 1 else 'NOT met'}).", end="")
    print("\n")


def target_speed() -> dict[str, Any]:
    """The issue 20 target: ``trackkeeper budget --strategy nlp-mpc --samples 1000`` (1 year) on 2 workers, twice
    (deterministic for the seed), and the ±100 m case; wall including the cluster start."""
    from analytics import cli_support

    out: dict[str, Any] = {}
    for band in (3900.0, 100.0):
        runs = [cli_support.run_budget(years=1.0, samples=1000, seed=1, deadband_m=band, strategy="nlp-mpc",
                                       progress=False, n_workers=2) for _ in range(2 if band == 3900.0 else 1)]
        out[f"{band:g}"] = {"runs": runs, "load": os.getloadavg()[0],
                            "deterministic": all(r["propellant_kg"] == runs[0]["propellant_kg"]
                                                 and r["maneuvers"] == runs[0]["maneuvers"] for r in runs)}
    return out


def print_target_speed(res: dict[str, Any]) -> None:
    print("## Target: 1000 one-year samples of nlp-mpc on 2 workers (issue 20)\n")
    print("`analytics.cli_support.run_budget(years=1, samples=1000, seed=1, strategy='nlp-mpc', n_workers=2)` (what "
          "`trackkeeper budget --strategy nlp-mpc --samples 1000` runs): CelesTrak from the first forecast day, every "
          "uncertainty on (defaults below). Wall includes the cluster start.\n")
    print("| band | wall s (runs) | load avg | deterministic | propellant P50/P90/P99 kg | ΔV P50/P90/P99 m/s | "
          "maneuvers P50/P90/P99 | P(leave band) | expected days outside |")
    print("|---|---|---|---|---|---|---|---|---|")
    for band, r in res.items():
        o = r["runs"][0]
        walls = " / ".join(f"{x['wall_s']:.1f}" for x in r["runs"])
        print(f"| ±{band} m | {walls} | {r['load']:.1f} | "
              f"{'yes' if r['deterministic'] else 'NO'} | {_pct(o['propellant_kg'])} | {_pct(o['dv_mps'])} | "
              f"{_pct(o['maneuvers'], '{:.0f}')} | {o['probability_outside_band']:.3f} | "
              f"{o['expected_days_outside_band']:.2f} |")
    o = next(iter(res.values()))["runs"][0]
    walls = [x["wall_s"] for x in next(iter(res.values()))["runs"]]
    print(f"\nTarget <= 60 s: {'met' if max(walls) <= 60 else 'NOT met'} ({max(walls):.1f} s). Uncertainty model: "
          f"{o['provenance']['uncertainty']}; storms: {o['provenance']['geomagnetic_storms']}.\n")


def chain() -> dict[str, Any]:
    """A one-year nlp budget as one 365.25-day plan and as 4 chained periods (the budget job, samples 0)."""
    from analytics.jobs import budget_job
    from analytics.outcome import JobContext
    from analytics.registry import default_registry

    reg = default_registry()
    ctx = JobContext(job_id="bench", progress=lambda f, m: None, strategies=reg.strategies)
    out = {}
    for n in (1, 4):
        t0 = time.perf_counter()
        res = budget_job({"request": {"years": 1.0, "scenario": {
            "strategy": "nlp", "horizon_days": 365.25 / n, "deadband": {"min_m": -3900.0, "max_m": 3900.0},
            "rehearsal": {"enabled": False}}}}, ctx)
        out[n] = {**res, "wall_s": time.perf_counter() - t0}
    return out


def print_chain(res: dict[str, Any]) -> None:
    print("## Chained periods (issue 20): one-year nlp budget, moderate, ±3.9 km\n")
    print("`POST /v1/budgets` with `samples` 0 (`analytics.jobs.budget_job`): the nlp plan path per period (truth "
          "targeting on, no rehearsal), each period from the state the previous left (D, mean a offset, mass; one "
          "preset profile across periods).\n")
    print("| periods | maneuvers | propellant kg | ΔV m/s | statuses | wall s |")
    print("|---|---|---|---|---|---|")
    for n, r in res.items():
        print(f"| {n} | {r['maneuver_count']} | {r['total_propellant_kg']:.4f} | {r['total_dv_mps']:.4f} | "
              f"{', '.join(p['status'] for p in r['periods'])} | {r['wall_s']:.0f} |")
    one, four = res[1]["total_propellant_kg"], res[4]["total_propellant_kg"]
    print(f"\n4 periods / 1 period: {100 * (four / one - 1):+.2f} % (target within 2 %: "
          f"{'met' if abs(four / one - 1) <= 0.02 else 'NOT met'}); before chaining: 15 burns / 0.864 kg vs "
          "10 / 0.697 kg (issue 20).\n")


def interpolation() -> list[tuple[str, float, float, float]]:
    rows = []
    for start in ("2026-07-01", "2019-06-01", "2014-01-01"):
        spec = _spec(years=1.0, samples=1, start=start)
        prof = B.load_budget_profile(spec)
        n_days = int(math.ceil(spec.horizon_s / 86400.0)) + 1
        lead = np.arange(n_days, dtype=float)  # as if every day were a forecast
        ls = B._scale_grid(B.forecast_error_model(), lead)
        basis = B.build_basis(spec, prof, ls)
        for x in (0.5 * (ls[3] + ls[4]), 0.5 * (ls[2] + ls[3]), 0.5 * (ls[0] + ls[1])):
            direct = F.drag_task(prof, spec.epoch.isoformat(), spec.horizon_s, spec.sat, spec.ref, float(x))
            rel = F.sample_adot(basis, np.full(basis.n, x)) / direct - 1.0
            rows.append((start, float(x), float(np.max(np.abs(rel))), float(np.mean(rel))))
    return rows


def _pct(p: dict[str, float], fmt: str = "{:.3f}") -> str:
    return " / ".join(fmt.format(p[k]) for k in ("p50", "p90", "p99"))


def print_speed(rows: list[dict[str, Any]], starts: dict[int, float]) -> None:
    print("## Speed: 1 vs 2 worker processes (Dask LocalCluster, threads_per_worker=1)\n")
    print("Request: CelesTrak predictions from the first forecast day of the shipped file "
          f"({B.default_start().date().isoformat()}), Galski law, seed 1, solar + execution + navigation "
          "uncertainty. Wall = `analytics.budget.run_budget` on a running cluster (basis tables, samples, "
          "aggregation); cluster start + first-task warm-up (imports, numba cache) for 1 / 2 workers: "
          f"{starts[1]:.1f} / {starts[2]:.1f} s, not included. Worker CPU = process time summed over the "
          "workers; cores used = worker CPU / wall (the driver's and scheduler's share is not counted). "
          "Parallelism the machine gave at the time (4 pure-Python CPU-burn tasks, 1 vs 2 workers): "
          f"{starts[11]:.2f} / {starts[12]:.2f} s, speed-up {starts[11] / starts[12]:.2f} (2.0 on an idle "
          "2-core machine).\n")
    print("| case | NRLMSIS tables | wall 1 worker s | wall 2 workers s | speed-up | worker CPU s 1 / 2 | "
          "cores used 1 / 2 | load avg after 1 / 2 | identical samples | propellant P50/P90/P99 kg | "
          "ΔV P50/P90/P99 m/s | maneuvers P50/P90/P99 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['grid']} | {r['w1']:.1f} | {r['w2']:.1f} | {r['w1'] / r['w2']:.2f} | "
              f"{r['cpu1']:.1f} / {r['cpu2']:.1f} | {r['cpu1'] / r['w1']:.2f} / {r['cpu2'] / r['w2']:.2f} | "
              f"{r['load1']:.1f} / {r['load2']:.1f} | {'yes' if r['identical'] else 'NO'} | {_pct(r['p'])} | "
              f"{_pct(r['dv'])} | {_pct(r['n'], '{:.0f}')} |")
    r0 = rows[0]
    print("\nTarget 1000 one-year samples <= 300 s (aim <= 60 s): "
          f"{'met' if max(r0['w1'], r0['w2']) <= 60 else 'NOT met'} ({r0['w1']:.1f} s on 1 worker, "
          f"{r0['w2']:.1f} s on 2). The sample tasks are independent; the speed-up is bounded by the basis (one "
          "mean-element geometry task and one NRLMSIS table per solar scale, ~0.2 s per simulated year each), "
          "which gates them, by the driver and scheduler sharing the 2 cores, and by whatever else runs on the "
          "machine (load average column).\n")


def print_accuracy(rows: list[dict[str, Any]], info: dict[str, Any]) -> None:
    print("## Accuracy of the fast model against the closed-loop truth simulator\n")
    print("Closed loop: `analytics.scenario.run_scenario` (Cowell truth J2..J6 + NRLMSIS 2.1 + Sun/Moon, GPS + "
          "Kalman navigator, the controller's smoothing, seed 1), 365 days from 2001-01-01 (the `2014` row: "
          "CelesTrak observed 2014). Fast model: nominal run (no Monte Carlo draws) of the same law with the "
          "filter lags; forecast = truth profile in both. Differences are fast - closed loop. Steady rate = "
          "propellant of burns 2..N over t_N - t_1, per year (free of where the cycle stands on day 365). "
          f"Closed-loop runs: {info['wall_closed_loop_s']:.0f} s for all, on 2 workers.\n")
    print("| case | maneuvers CL / fast | total Δa m CL / fast | ΔV m/s CL / fast | propellant kg CL / fast | "
          "propellant diff | steady rate kg/yr CL / fast (diff) | time outside band d CL / fast | fast wall ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        cl, f = r["cl"], r["fast"]
        diff = f.total_propellant_kg / cl["propellant_kg"] - 1.0
        rc = steady_rate_kg_per_year(cl["t_s"], cl["propellant_per_burn_kg"])
        rf = steady_rate_kg_per_year(f.t_s, f.propellant_kg)
        print(f"| {r['case']} | {cl['maneuver_count']} / {f.maneuver_count} | {cl['total_delta_a_m']:.1f} / "
              f"{f.total_delta_a_m:.1f} | {cl['total_dv_mps']:.4f} / {f.total_dv_mps:.4f} | "
              f"{cl['propellant_kg']:.4f} / {f.total_propellant_kg:.4f} | {100 * diff:+.2f} % | "
              f"{rc:.4f} / {rf:.4f} ({100 * (rf / rc - 1):+.2f} %) | "
              f"{cl['time_outside_band_s'] / 86400:.1f} / {f.time_outside_band_s / 86400:.1f} | {r['fast_ms']:.1f} |")
    if info.get("cl"):
        cl_rows = info["cl"]
        mc = info["mc"]
        counts = [r["maneuver_count"] for r in cl_rows]
        props = [r["propellant_kg"] for r in cl_rows]
        outs = [r["time_outside_band_s"] / 86400 for r in cl_rows]
        sd, sv = B.NAV_SIGMAS["long"]
        print("\nNavigation noise at ±100 m (moderate, Galski, 365 d): closed loop with seeds "
              f"{', '.join(map(str, NOISE_SEEDS))} vs the fast model's Monte Carlo with navigation noise only "
              f"(sigma_D {sd:g} m, sigma_D' {sv:g} m/day; no solar, no execution error), 200 samples:\n")
        print("| | maneuvers | propellant kg | time outside band d |")
        print("|---|---|---|---|")
        print(f"| closed loop, {len(cl_rows)} seeds: min..max | {min(counts)}..{max(counts)} | "
              f"{min(props):.4f}..{max(props):.4f} | {min(outs):.1f}..{max(outs):.1f} |")
        m, p, o = mc["maneuvers"], mc["propellant_kg"], mc["time_outside_band_s"]
        print(f"| fast model: P50 (min..max) | {m['p50']:.0f} ({m['min']:.0f}..{m['max']:.0f}) | {p['p50']:.4f} "
              f"({p['min']:.4f}..{p['max']:.4f}) | {o['p50'] / 86400:.1f} ({o['min'] / 86400:.1f}.."
              f"{o['max'] / 86400:.1f}) |")
    print("\nThe total Δa of a year is set by the drag decay, so propellant agrees up to the phase of the cycle "
          "on the last day (a burn more or less is 1/N of the total: the steady rate removes it). Time outside "
          "the band is a property of the law (Galski Eq 12 with D-ddot at the burn overshoots D_min when D-ddot "
          "falls during the arc; the filter lags overshoot D_max at ±100 m): the fast model gives its size, not "
          "the exact figure (no short-period ripple, no navigation bias of the smoothed D). The constant-"
          "amplitude law's limit cycle (it wanders far outside ±100 m in the closed loop) is not reproduced: "
          "its count and propellant are, to a few per cent.\n")


def print_interpolation(rows: list[tuple[str, float, float, float]]) -> None:
    print("## Density interpolation across solar scales\n")
    print("a_dot from the cubic spline in ln(scale) through the NRLMSIS tables vs a table computed directly at "
          "mid-points between nodes (one year, every day perturbed):\n")
    print("| start | ln(scale) | max abs rel. error | mean rel. error |")
    print("|---|---|---|---|")
    for start, x, mx, mean in rows:
        print(f"| {start} | {x:+.3f} | {100 * mx:.3f} % | {100 * mean:+.3f} % |")
    print()


def print_model() -> None:
    model = B.forecast_error_model()
    print("## Solar forecast error model (from the CelesTrak observed record)\n")
    d = model.to_dict()
    print(f"{d['method']}; {d['record']}, {d['cycles']} complete cycles.\n")
    print("| lead | 0 | 12 mo | 24 mo | 36 mo | 48 mo | 60 mo |")
    print("|---|---|---|---|---|---|---|")
    print("| rms ln error of the level | " + " | ".join(f"{v:.3f}" for v in d["sigma_ln_level"].values()) + " |")
    print(f"\nMonthly scatter about the smoothed cycle: sigma {model.sigma_month:.3f} (ln), lag-1 correlation "
          f"{model.phi_month:.2f} (AR(1) per month).\n")


def print_five(five: B.BudgetResult, fan: str | None) -> None:
    d5 = five.to_dict()
    print("## The 5-year budget (`trackkeeper budget --years 5 --samples 200 --seed 1`)\n")
    print(f"Start {d5['settings']['start']}, Galski ±3.9 km, CBERS 1450 kg, Isp 215 s; years are Julian years "
          f"(365.25 d) from the start. Total propellant P50/P90/P99 {_pct(d5['propellant_kg'])} kg, ΔV "
          f"{_pct(d5['dv_mps'])} m/s (nominal forecast: {d5['nominal']['propellant_kg']:.3f} kg).\n")
    print("| year | start | propellant P50 / P90 / P99 kg | ΔV P50 / P90 / P99 m/s | maneuvers P50 | nominal kg |")
    print("|---|---|---|---|---|---|")
    for y in d5["per_year"]:
        print(f"| {y['year']} | {y['start'][:16]} | {_pct(y['propellant_kg'])} | {_pct(y['dv_mps'])} | "
              f"{y['maneuvers']['p50']:.0f} | {y['nominal_propellant_kg']:.3f} |")
    if fan:
        B.fan_chart(five, fan)
        print(f"\nFan chart: `{fan}`.")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="one speed case and one validation case")
    ap.add_argument("--fan", default=None, help="write the 5-year fan chart PNG here")
    ap.add_argument("--only", choices=("speed", "accuracy", "strategies", "target", "chain"), default=None,
                    help="run one section")
    ap.add_argument("--closed-loop-cache", default=None,
                    help="JSONL of closed-loop rows (read if present, else written)")
    args = ap.parse_args()
    if args.only in ("strategies", "target", "chain"):
        print("# Fuel budgets: issue 20 sections\n")
        print(f"Command: `PYTHONPATH=. python -m benchmarks.budget --only {args.only}` "
              f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load {os.getloadavg()[0]:.1f})\n")
        if args.only == "strategies":
            print_accuracy_all(accuracy_all(args.closed_loop_cache))
        elif args.only == "target":
            print_target_speed(target_speed())
        else:
            print_chain(chain())
        return
    t_all = time.perf_counter()
    load0 = os.getloadavg()[0]
    speed_rows, starts, five = speed(args.quick) if args.only != "accuracy" else ([], {}, None)
    acc_rows, acc_info = accuracy(args.quick) if args.only != "speed" else ([], {})
    interp_rows = interpolation() if args.only is None else []
    versions = B._versions()
    print("# Fuel budgets: Monte Carlo speed and fast-model accuracy (issue 7)\n")
    print("Command: `PYTHONPATH=. python -m benchmarks.budget > benchmarks/results/budget.md` "
          f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores, 1-minute load "
          f"average at the start {load0:.2f}; total {time.perf_counter() - t_all:.0f} s)\n")
    print("Versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()) + f", {platform.machine()}.\n")
    if speed_rows:
        print_speed(speed_rows, starts)
    if acc_rows:
        print_accuracy(acc_rows, acc_info)
    if interp_rows:
        print_interpolation(interp_rows)
    print_model()
    if five is not None:
        print_five(five, args.fan)


if __name__ == "__main__":
    main()
