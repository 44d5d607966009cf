"""Figures in the style of Galski & Orlando Figs 2-9: ground-track drift D(t) with the dead-band, and
the Δa of each maneuver as a stem plot. PNG files, drawn with matplotlib's Agg canvas directly (no
pyplot, no global backend switch: safe in servers and threads).

The drift figure draws the truth D underneath (wide, translucent) and the controller's estimated and
smoothed D over it in other styles; their difference from the truth (metres) has a panel of its own,
since on the band's kilometre scale they coincide. The dead-band and any control limits are in the legend.
D > 0 is east of the reference ground track (Galski & Orlando Eq 1, models/drift.py)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from analytics.closed_loop import SimulationResult
from models.errors import InputError

__all__ = ["drift_figure", "plot_drift", "plot_maneuvers", "plot_result"]

SECONDS_PER_DAY = 86400.0  # s


def _save(fig: Figure, path: str | Path) -> Path:
    p = Path(path)
    if p.suffix.lower() != ".png":
        raise InputError(f"path: '{p}' must end in .png")
    p.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(p, dpi=120)
    return p


def drift_figure(result: SimulationResult, title: str | None = None, limits_m: Sequence[float] | None = None,
                 show_estimate: bool = True) -> Figure:
    """D(t) in km over days: the truth (orbit-averaged) underneath, the controller's estimated (orbit mean,
    with navigation) and smoothed D (where the controller exposes one) over it; the dead-band
    ±deadband_m and the control limits ``limits_m`` (e.g. the controller's D_max, D_min; drawn when they
    differ from the band), each labelled; maneuver epochs marked. With an estimate shown, a second panel
    gives estimate − truth in metres."""
    s = result.series
    days = s.t_s / SECONDS_PER_DAY
    truth_m = np.asarray(s.true_drift_m, dtype=float)
    shown: list[tuple[str, np.ndarray, dict[str, object]]] = []
    if show_estimate and result.config.navigation and np.any(np.isfinite(s.est_drift_avg_m)):
        shown.append(("estimated D (orbit mean)", np.asarray(s.est_drift_avg_m, dtype=float),
                      {"color": "C1", "lw": 0.9, "ls": "-", "zorder": 3}))
    if show_estimate and np.any(np.isfinite(s.smoothed_drift_m)):
        shown.append(("controller smoothed D", np.asarray(s.smoothed_drift_m, dtype=float),
                      {"color": "C2", "lw": 0.9, "ls": "--", "zorder": 4}))
    fig = Figure(figsize=(9.0, 5.6 if shown else 4.0))
    if shown:
        ax, ax_r = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.4, 1]})
    else:
        ax, ax_r = fig.add_subplot(1, 1, 1), None
    ax.plot(days, truth_m / 1e3, color="C0", lw=2.6, alpha=0.45, zorder=2, label="true D (orbit mean)")
    for label, d, style in shown:
        ax.plot(days, d / 1e3, label=label, **style)
    band = result.config.deadband_m
    ax.axhline(band / 1e3, color="C3", lw=1.0, ls="--", zorder=1, label=f"dead-band ±{band:g} m")
    ax.axhline(-band / 1e3, color="C3", lw=1.0, ls="--", zorder=1)
    limits = sorted(float(y) for y in (limits_m or ()))
    if limits and not (len(limits) == 2 and np.allclose(limits, [-band, band])):  # the band: drawn already
        for k, y in enumerate(limits):
            ax.axhline(y / 1e3, color="C1", lw=0.8, ls=":", zorder=1,
                       label=("control limits " + ", ".join(f"{v:g}" for v in limits) + " m") if k == 0 else None)
    for m in result.maneuvers:
        ax.axvline(m.t_exec_s / SECONDS_PER_DAY, color="0.85", lw=0.5, zorder=0)
    ax.set_ylabel("ground-track drift D (km)\n> 0: east of the reference")
    ax.set_xlim(days[0], days[-1])
    ax.set_title(title or f"Ground track drift ({result.controller_name}, "
                          f"{result.summary['maneuver_count']} maneuver(s))")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper right", fontsize=8)
    if ax_r is not None:
        for label, d, style in shown:
            ax_r.plot(days, d - truth_m, label=label.split(" (")[0] + " − truth", **style)
        ax_r.axhline(0.0, color="0.4", lw=0.6, zorder=1)
        ax_r.set_ylabel("minus true D (m)")
        ax_r.grid(True, lw=0.3)
        ax_r.legend(loc="upper right", fontsize=8)
    (ax_r or ax).set_xlabel("time (days)")
    fig.tight_layout()
    return fig


def plot_drift(result: SimulationResult, path: str | Path, title: str | None = None,
               limits_m: Sequence[float] | None = None, show_estimate: bool = True) -> Path:
    """:func:`drift_figure` written as a PNG file."""
    return _save(drift_figure(result, title, limits_m, show_estimate), path)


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
