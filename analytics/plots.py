"""Figures in the style of Galski & Orlando Figs 2-9: ground-track drift D(t) with the dead-band, and
the Δa of each maneuver as a stem plot. PNG files, drawn with matplotlib's Agg canvas directly (no
pyplot, no global backend switch: safe in servers and threads)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from analytics.closed_loop import SimulationResult
from models.errors import InputError

__all__ = ["plot_drift", "plot_maneuvers", "plot_result"]

SECONDS_PER_DAY = 86400.0  # s


def _save(fig: Figure, path: str | Path) -> Path:
    p = Path(path)
    if p.suffix.lower() != ".png":
        raise InputError(f"path: '{p}' must end in .png")
    p.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(p, dpi=120)
    return p


def plot_drift(result: SimulationResult, path: str | Path, title: str | None = None,
               limits_m: Sequence[float] | None = None, show_estimate: bool = True) -> Path:
    """D(t) in km over days (truth, orbit-averaged), the dead-band ±deadband_m and optional control
    limits (e.g. the controller's D_max, D_min), with maneuver epochs marked."""
    s = result.series
    days = s.t_s / SECONDS_PER_DAY
    fig = Figure(figsize=(9.0, 4.0))
    ax = fig.add_subplot(1, 1, 1)
    if show_estimate and np.any(np.isfinite(s.smoothed_drift_m)):
        ax.plot(days, s.smoothed_drift_m / 1e3, color="0.65", lw=0.7, label="controller smoothed D")
    elif show_estimate and result.config.navigation:
        ax.plot(days, s.est_drift_avg_m / 1e3, color="0.65", lw=0.7, label="estimated D (orbit mean)")
    ax.plot(days, s.true_drift_m / 1e3, color="C0", lw=1.2, label="true D (orbit mean)")
    band = result.config.deadband_m / 1e3
    for y in (band, -band):
        ax.axhline(y, color="C3", lw=1.0, ls="--")
    for y in limits_m or ():
        ax.axhline(y / 1e3, color="C1", lw=0.8, ls=":")
    for m in result.maneuvers:
        ax.axvline(m.t_exec_s / SECONDS_PER_DAY, color="0.85", lw=0.5, zorder=0)
    ax.set_xlabel("time (days)")
    ax.set_ylabel("ground-track drift D (km)")
    ax.set_xlim(days[0], days[-1])
    ax.set_title(title or f"Ground track drift ({result.controller_name}, "
                          f"{result.summary['maneuver_count']} maneuver(s))")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def plot_maneuvers(result: SimulationResult, path: str | Path, title: str | None = None) -> Path:
    """Commanded Δa of each maneuver (m) at its execution epoch, as a stem plot."""
    fig = Figure(figsize=(9.0, 3.5))
    ax = fig.add_subplot(1, 1, 1)
    t = np.array([m.t_exec_s for m in result.maneuvers]) / SECONDS_PER_DAY
    da = np.array([m.delta_a_cmd_m for m in result.maneuvers])
    if t.size:
        markers, stems, base = ax.stem(t, da)
        markers.set_markersize(3)
        stems.set_linewidth(0.8)
        base.set_linewidth(0.5)
    ax.set_xlim(0.0, result.config.days)
    ax.set_xlabel("time (days)")
    ax.set_ylabel("Δa (m)")
    total = result.summary["total_delta_a_m"]
    ax.set_title(title or f"Semi-major axis maneuvers: {t.size}, total Δa = {total:.1f} m")
    ax.grid(True, lw=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_result(result: SimulationResult, out_dir: str | Path, prefix: str = "run",
                limits_m: Sequence[float] | None = None) -> dict[str, Path]:
    """Both figures as ``<prefix>_drift.png`` and ``<prefix>_maneuvers.png`` in ``out_dir``."""
    out = Path(out_dir)
    return {
        "drift": plot_drift(result, out / f"{prefix}_drift.png", limits_m=limits_m),
        "maneuvers": plot_maneuvers(result, out / f"{prefix}_maneuvers.png"),
    }
