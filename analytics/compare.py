"""Optimal vs analytic maneuver counts: a sweep of solar profiles x dead-bands x strategies, one
closed-loop run (analytics/scenario.run_scenario) per Dask task.

Strategies (row ``strategy``):

* ``constant-amplitude`` -- the fixed-Delta-a law (ref [1] of Galski & Orlando; 3 m), closed loop;
* ``kuga`` -- Kuga's analytic law re-planned after each burn (planner/kuga_control.py), closed loop;
* ``galski`` -- Galski & Orlando's autonomous procedure (Eqs 2-13), closed loop;
* ``nlp-open-loop`` -- the optimal plan (planner/nlp.py ``plan_optimal``) from perfect knowledge of the
  profile, executed open loop in the truth simulator;
* ``nlp-mpc`` -- the receding-horizon NLP (planner/mpc.py) in the closed loop;
* ``count-lower-bound`` -- the proven lower bound on the count (planner/bounds.py ``count_lower_bound``:
  the window greedy on the relaxed problem, perfect knowledge of D'' from the mean-element model);
  only ``maneuver_count`` is a number, the other columns are empty.

A strategy whose planner module is not in this build gives a row with ``status = 'not available'``
and empty numbers (never a made-up figure); a run that fails gives ``status = 'error'`` and the
message. All closed-loop runs of a cell share the truth, the GPS/navigation noise and the seed.

Profiles: the presets (``moderate``, ``critical``, ``critical_360``, ``quiet``), a CelesTrak year
``'YYYY'`` (e.g. 2001 maximum, 2008 minimum, 2014 second maximum of cycle 24 / 2016 declining) and
the ``@shift=N`` / ``@scale=k`` modifiers of ``analytics.scenario.load_profile``. A year profile
starts on 1 January of that year (the simulation epoch is moved there).
"""

from __future__ import annotations

import csv
import importlib
import importlib.util
import io
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from analytics.scenario import Scenario, load_profile, run_scenario, scenario_inputs
from models.errors import InputError
from models.reference import ReferenceOrbit
from models.satellite import DEFAULT_PRESET, Satellite
from planner.controller import ManeuverCommand, Observation

__all__ = [
    "DEFAULT_DEADBANDS_M",
    "DEFAULT_PROFILES",
    "ROW_FIELDS",
    "STRATEGIES",
    "Cell",
    "CompareResult",
    "PlanController",
    "plot_counts",
    "plot_drift_overlays",
    "run_cell",
    "run_sweep",
    "sweep_cells",
    "to_markdown",
    "write_csv",
    "write_markdown",
]

STRATEGIES = ("constant-amplitude", "kuga", "galski", "nlp-open-loop", "nlp-mpc", "count-lower-bound")
ALIASES = {"constant": "constant-amplitude", "lower-bound": "count-lower-bound", "nlp": "nlp-open-loop",
           "mpc": "nlp-mpc", "bound": "count-lower-bound"}
LAW_OF = {"constant-amplitude": "constant", "kuga": "kuga", "galski": "galski", "nlp-mpc": "nlp-mpc"}
DEFAULT_PROFILES = ("moderate", "critical", "2001", "2008", "2016")
DEFAULT_DEADBANDS_M = (100.0, 500.0, 1000.0, 3900.0)
ROW_FIELDS = ("profile", "deadband_m", "strategy", "maneuver_count", "total_delta_a_m", "total_dv_mps",
              "propellant_kg", "time_outside_band_s", "wall_s", "status", "note")
MAX_CELLS = 2000
ProgressHook = Callable[[int, int], None]


@dataclass(frozen=True)
class Cell:
    profile: str
    deadband_m: float
    strategy: str
    days: float
    seed: int
    satellite: Satellite | str = DEFAULT_PRESET  # a Satellite or a preset name
    reference: ReferenceOrbit | str = DEFAULT_PRESET  # a ReferenceOrbit or a preset name

    def scenario(self) -> Scenario:
        """The cell's closed loop; its epoch is the profile's first day (a CelesTrak year's 1 January)."""
        return Scenario(law=LAW_OF.get(self.strategy, "galski"), profile=self.profile, deadband_m=self.deadband_m,
                        days=self.days, seed=self.seed, satellite=self.satellite, reference=self.reference)


def _strategy(name: object) -> str:
    if not isinstance(name, str):
        raise InputError(f"strategies: {name!r} is not one of {', '.join(STRATEGIES)}")
    s = ALIASES.get(name.strip().lower(), name.strip().lower())
    if s not in STRATEGIES:
        raise InputError(f"strategies: {name!r} is not one of {', '.join(STRATEGIES)}")
    return s


def sweep_cells(profiles: Sequence[str], deadbands_m: Sequence[float], strategies: Sequence[str] | None = None,
                days: float = 365.0, seed: int = 1, satellite: Satellite | str = DEFAULT_PRESET,
                reference: ReferenceOrbit | str = DEFAULT_PRESET) -> list[Cell]:
    """The cells of a sweep, every input validated (profiles loaded) before any work."""
    if isinstance(profiles, str) or not profiles:
        raise InputError(f"profiles: {profiles!r} must be a non-empty list of profile names")
    if isinstance(deadbands_m, str | bytes) or not deadbands_m:
        raise InputError(f"deadbands_m: {deadbands_m!r} must be a non-empty list of dead-bands in m")
    strats = [_strategy(s) for s in (strategies if strategies is not None else STRATEGIES)]
    if not strats:
        raise InputError("strategies: the list is empty; allowed: " + ", ".join(STRATEGIES))
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= int(seed) < 2**63:
        raise InputError(f"seed: {seed!r} is outside the allowed range 0..2^63-1 (an int)")
    bands: list[float] = []
    for b in deadbands_m:
        ok = isinstance(b, int | float | np.integer | np.floating) and not isinstance(b, bool)
        if not (ok and math.isfinite(float(b)) and 1.0 <= float(b) <= 100e3):
            raise InputError(f"deadbands_m: {b!r} is outside the allowed range [1, 100000] m")
        bands.append(float(b))
    cells = [Cell(str(p), b, s, float(days), int(seed), satellite, reference)
             for p in profiles for b in bands for s in strats]
    if len(cells) > MAX_CELLS:
        raise InputError(f"sweep: {len(cells)} cells is outside the allowed range 1..{MAX_CELLS}")
    seen: set[str] = set()
    for c in cells:
        c.scenario()  # validates days, dead-band
        if c.profile not in seen:
            seen.add(c.profile)
            if not isinstance(c.profile, str) or not c.profile:
                raise InputError(f"profiles: {c.profile!r} is not a profile name")
            load_profile(c.profile, None, c.days)  # InputError for unknown names / coverage
    return cells


# --------------------------------------------------------------------------------------------------
# availability of the optimal planners
# --------------------------------------------------------------------------------------------------
def _module_has(module: str, attr: str) -> bool:
    try:
        if importlib.util.find_spec(module) is None:
            return False
        return hasattr(importlib.import_module(module), attr)
    except ImportError:
        return False


def availability(strategy: str) -> tuple[bool, str]:
    """Whether this build can run ``strategy`` and, if not, why."""
    if strategy == "nlp-open-loop":
        ok = _module_has("planner.nlp", "plan_optimal")
        return ok, "" if ok else "planner/nlp.py (plan_optimal) is not in this build"
    if strategy == "nlp-mpc":
        ok = importlib.util.find_spec("planner.mpc") is not None
        return ok, "" if ok else "planner/mpc.py is not in this build"
    if strategy == "count-lower-bound":
        ok = _module_has("planner.milp", "count_lower_bound") and _module_has("planner.prediction", "ControlProblem")
        return ok, "" if ok else "planner/milp.py (count_lower_bound) is not in this build"
    return True, ""


def _row(cell: Cell, status: str = "ok", note: str = "", **values: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"profile": cell.profile, "deadband_m": cell.deadband_m, "strategy": cell.strategy,
                           "maneuver_count": None, "total_delta_a_m": None, "total_dv_mps": None,
                           "propellant_kg": None, "time_outside_band_s": None, "wall_s": None,
                           "status": status, "note": note}
    row.update(values)
    return row


# --------------------------------------------------------------------------------------------------
# tasks
# --------------------------------------------------------------------------------------------------
class PlanController:
    """Executes a fixed plan open loop: each maneuver is commanded at the first observation at or after
    its epoch (the closed loop then realises it: one tangential burn or the two-burn pair)."""

    name = "plan-open-loop"

    def __init__(self, maneuvers: Sequence[Any]) -> None:
        self._queue = sorted(maneuvers, key=lambda m: float(m.epoch_s))
        self._next = 0

    def observe(self, obs: Observation) -> ManeuverCommand | None:
        if self._next < len(self._queue) and obs.t_s >= float(self._queue[self._next].epoch_s):
            m = self._queue[self._next]
            self._next += 1
            return ManeuverCommand(obs.t_s, float(m.delta_a_m), float(m.delta_ex), float(m.delta_ey),
                                   reason=f"planned at {float(m.epoch_s):.0f} s")
        return None

    def notify_executed(self, cmd: ManeuverCommand, t_s: float) -> None:
        return None


@dataclass(frozen=True)
class _Knowledge:
    """Perfect knowledge of a cell for the planners: D'' of the truth profile from the mean-element model
    (held at the reference a) on an hourly grid, and the reference initial state."""

    ref: Any
    satellite: Any
    t_grid_s: np.ndarray
    ddot_mps2: np.ndarray
    d_dot0_mps: float
    ex0: float
    ey0: float
    horizon_s: float


def _knowledge(cell: Cell) -> _Knowledge:
    from models.truth import default_truth, mean_element_model
    from planner.prediction import ddot_profile_from_mean_model, drift_rate_from_mean_model

    sc = cell.scenario()
    sat, ref, epoch, prof, _ = scenario_inputs(sc)
    mp, ini = mean_element_model(default_truth(sat, epoch, prof, ref), ref)
    horizon = sc.days * 86400.0
    grid = np.arange(0.0, horizon + 2 * 3600.0, 3600.0)
    ddot = ddot_profile_from_mean_model(mp, ini, grid, hold_reference_a=True)
    return _Knowledge(ref, sat, np.asarray(ddot.t_s), np.asarray(ddot.ddot_mps2), drift_rate_from_mean_model(mp, ini),
                      float(ini.mean.ex), float(ini.mean.ey), horizon)


def _control_problem(cell: Cell, k: _Knowledge) -> Any:
    from planner.prediction import ControlProblem, DdotProfile, DriftState, PredictionModel

    model = PredictionModel.from_reference(k.ref, DdotProfile(k.t_grid_s, k.ddot_mps2, source="mean-element model"))
    x0 = DriftState(0.0, 0.0, k.d_dot0_mps, k.ex0, k.ey0)
    return ControlProblem(model, x0, -cell.deadband_m, cell.deadband_m, k.horizon_s)


def _closed_loop_row(cell: Cell, sc: Scenario, t0: float) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray]]:
    res = run_scenario(sc)
    s = res.summary
    row = _row(cell, maneuver_count=int(s["maneuver_count"]), total_delta_a_m=float(s["total_delta_a_m"]),
               total_dv_mps=float(s["total_dv_mps"]), propellant_kg=float(s["propellant_kg"]),
               time_outside_band_s=float(s["time_outside_band_s"]), wall_s=time.perf_counter() - t0,
               note=f"seed {cell.seed}, {cell.days:g} d")
    return row, (res.series.t_s / 86400.0, res.series.true_drift_m)


def _open_loop_row(cell: Cell, t0: float) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray] | None]:
    from analytics.closed_loop import SimulationConfig, simulate

    nlp = importlib.import_module("planner.nlp")
    k = _knowledge(cell)
    plan = nlp.plan_optimal(k.ref, k.t_grid_s, k.ddot_mps2, 0.0, k.d_dot0_mps, (-cell.deadband_m, cell.deadband_m),
                            k.horizon_s, satellite=k.satellite, ex0=k.ex0, ey0=k.ey0)
    sc = cell.scenario()
    sat, ref, epoch, prof, _ = scenario_inputs(sc)
    cfg = SimulationConfig(days=sc.days, deadband_m=sc.deadband_m, navigation=sc.navigation, seed=sc.seed)
    res = simulate(cfg, PlanController(plan.maneuvers), prof, sat, ref, epoch)
    s = res.summary
    lb = getattr(plan, "count_lower_bound", None)
    row = _row(cell, maneuver_count=int(s["maneuver_count"]), total_delta_a_m=float(s["total_delta_a_m"]),
               total_dv_mps=float(s["total_dv_mps"]), propellant_kg=float(s["propellant_kg"]),
               time_outside_band_s=float(s["time_outside_band_s"]), wall_s=time.perf_counter() - t0,
               note=f"plan {plan.status}, {plan.maneuver_count} planned, count lower bound {lb}; "
                    f"open loop in the truth, seed {cell.seed}")
    return row, (res.series.t_s / 86400.0, res.series.true_drift_m)


def _bound_row(cell: Cell, t0: float) -> dict[str, Any]:
    from planner.bounds import count_lower_bound

    lb = count_lower_bound(_control_problem(cell, _knowledge(cell)))
    note = ("proven" if lb.proven else "not proven: " + lb.notes) + f"; Kuga cover bound {lb.kuga_cover}"
    return _row(cell, maneuver_count=int(lb.count), wall_s=time.perf_counter() - t0, note=note)


def run_cell(cell: Cell) -> dict[str, Any]:
    """One cell: ``{'row': ..., 'series': (t_days, D_m) or None}``. Runs where it is called (a task)."""
    t0 = time.perf_counter()
    ok, why = availability(cell.strategy)
    if not ok:
        return {"row": _row(cell, status="not available", note=why), "series": None}
    try:
        if cell.strategy == "count-lower-bound":
            return {"row": _bound_row(cell, t0), "series": None}
        if cell.strategy == "nlp-open-loop":
            row, series = _open_loop_row(cell, t0)
            return {"row": row, "series": series}
        row, series2 = _closed_loop_row(cell, cell.scenario(), t0)
        return {"row": row, "series": series2}
    except InputError as exc:  # e.g. the scenario does not know 'nlp-mpc' yet
        status = "not available" if "not available" in str(exc) else "error"
        return {"row": _row(cell, status=status, note=str(exc), wall_s=time.perf_counter() - t0), "series": None}
    except Exception as exc:  # noqa: BLE001 - a failing run is a row, the sweep goes on
        return {"row": _row(cell, status="error", note=f"{type(exc).__name__}: {exc}",
                            wall_s=time.perf_counter() - t0), "series": None}


@dataclass(frozen=True)
class CompareResult:
    rows: list[dict[str, Any]]
    series: dict[tuple[str, float, str], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    wall_s: float = 0.0


def run_sweep(cells: Sequence[Cell], client: Any = None, progress: ProgressHook | None = None) -> CompareResult:
    """Run every cell (one Dask task each; in this process when ``client`` is None), rows in cell order.
    Strategies that are not available are answered in the driver (no task)."""
    t0 = time.perf_counter()
    outputs: list[dict[str, Any] | None] = [None] * len(cells)
    todo: list[int] = []
    for i, c in enumerate(cells):
        ok, why = availability(c.strategy)
        if ok:
            todo.append(i)
        else:
            outputs[i] = {"row": _row(c, status="not available", note=why), "series": None}
    total = len(cells)
    done = total - len(todo)
    if progress is not None:
        progress(done, total)
    if client is None:
        for i in todo:
            outputs[i] = run_cell(cells[i])
            done += 1
            if progress is not None:
                progress(done, total)
    else:
        as_completed = importlib.import_module("distributed").as_completed
        futures = {client.submit(run_cell, cells[i], pure=False): i for i in todo}
        for fut in as_completed(list(futures)):
            outputs[futures[fut]] = fut.result()
            done += 1
            if progress is not None:
                progress(done, total)
    rows = [o["row"] for o in outputs if o is not None]
    series = {(cells[i].profile, cells[i].deadband_m, cells[i].strategy): o["series"]
              for i, o in enumerate(outputs) if o is not None and o["series"] is not None}
    return CompareResult(rows, series, time.perf_counter() - t0)


# --------------------------------------------------------------------------------------------------
# writers
# --------------------------------------------------------------------------------------------------
def _fmt(v: Any, key: str) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if key == "time_outside_band_s":
            return f"{v:.0f}"
        if key in ("propellant_kg", "total_dv_mps"):
            return f"{v:.4f}"
        if key in ("total_delta_a_m", "wall_s"):
            return f"{v:.1f}"
        return f"{v:g}"
    return str(v)


def write_csv(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    p = Path(path)
    with p.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(ROW_FIELDS), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in ROW_FIELDS})
    return p


def to_markdown(rows: Sequence[dict[str, Any]]) -> str:
    head = ["profile", "dead-band m", "strategy", "maneuvers", "total Δa m", "total ΔV m/s", "propellant kg",
            "time outside s", "wall s", "status", "note"]
    out = io.StringIO()
    out.write("| " + " | ".join(head) + " |\n")
    out.write("|" + "---|" * len(head) + "\n")
    for r in rows:
        cells = [_fmt(r.get(k), k).replace("|", "/") for k in ROW_FIELDS]
        out.write("| " + " | ".join(cells) + " |\n")
    return out.getvalue()


def write_markdown(rows: Sequence[dict[str, Any]], path: str | Path, title: str | None = None) -> Path:
    p = Path(path)
    text = (f"# {title}\n\n" if title else "") + to_markdown(rows)
    p.write_text(text, encoding="utf-8")
    return p


# --------------------------------------------------------------------------------------------------
# plots
# --------------------------------------------------------------------------------------------------
def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_counts(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """Maneuver count vs dead-band per strategy, one panel per profile (log-log); the lower bound dashed."""
    plt = _pyplot()
    profiles = list(dict.fromkeys(r["profile"] for r in rows))
    fig, axes = plt.subplots(1, len(profiles), figsize=(4.5 * len(profiles), 4), squeeze=False)
    for ax, prof in zip(axes[0], profiles, strict=True):
        for strat in STRATEGIES:
            pts = sorted((r["deadband_m"], r["maneuver_count"]) for r in rows
                         if r["profile"] == prof and r["strategy"] == strat and r["maneuver_count"] is not None)
            if not pts:
                continue
            x, y = zip(*pts, strict=True)
            style = "k--" if strat == "count-lower-bound" else "-o"
            ax.plot(x, [max(v, 0.8) for v in y], style, label=strat, ms=4)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("dead-band ± m")
        ax.set_title(prof)
        ax.grid(alpha=0.3, which="both")
    axes[0][0].set_ylabel("maneuvers")
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_drift_overlays(result: CompareResult, out_dir: str | Path) -> list[Path]:
    """One PNG per (profile, dead-band): the truth D(t) of every simulated strategy and the band."""
    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    groups: dict[tuple[str, float], list[tuple[str, tuple[np.ndarray, np.ndarray]]]] = {}
    for (prof, band, strat), s in result.series.items():
        groups.setdefault((prof, band), []).append((strat, s))
    paths = []
    for (prof, band), items in groups.items():
        fig, ax = plt.subplots(figsize=(9, 4))
        for strat, (t, d) in items:
            ax.plot(t, d, lw=0.8, label=strat)
        ax.axhline(band, color="k", lw=0.8, ls="--")
        ax.axhline(-band, color="k", lw=0.8, ls="--")
        ax.set_xlabel("days")
        ax.set_ylabel("D (m)")
        ax.set_title(f"{prof}, ±{band:g} m")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
        fig.tight_layout()
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in prof)
        p = out / f"drift_{safe}_{band:g}m.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths
