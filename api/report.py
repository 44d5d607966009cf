"""HTML reports: one self-contained page each (no scripts, no external resources).

Two pages share the same machinery (page frame and CSS, the drift figure, the fuel table, the
maneuver table, the provenance block):

* :func:`render_report` -- a plan (``GET /v1/plans/{id}/report``, ``trackkeeper plan --report``):
  status and message; the fuel figures (maneuver count, total ΔV, propellant, masses, budget); the
  drift figure (PNG rendered with matplotlib's Agg canvas, embedded as base64): the plan's D(t)
  (the strategy's prediction: the planner's model for nlp/milp/kuga, the truth closed loop for
  galski/constant) against the dead-band with the maneuver epochs, the open-loop truth D(t) of the
  verification when the verifier supplies it (``verification.summary["drift_series"]``), and the
  cumulative propellant; the maneuver table; the infeasibility (if any); the verification; the
  provenance and the request.
* :func:`render_simulation_report` -- a closed-loop run (``trackkeeper simulate --report``): the
  truth D(t) (wide, translucent, underneath) with the controller's estimated and smoothed D drawn over
  it and, in their own panel, their difference from the truth (metres: on the band's kilometre scale
  they coincide); the requirement band and the control limits, each in the legend; the executed
  maneuvers, the fuel figures and the run's provenance.
* :func:`closed_loop_section` -- the closed-loop comparison table of ``make run``'s page (times in days).

Every page states D's sign convention (:data:`D_CONVENTION`), names the satellite (and its object id
only when one is known) and folds the provenance into a collapsible, wrapped block.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any

from analytics.verify import SERIES_KEY
from api.schemas import PlanResponse

if TYPE_CHECKING:
    from matplotlib.figure import Figure

if TYPE_CHECKING:  # analytics is imported only by the callers that pass its results
    from analytics.closed_loop import SimulationResult

# models/drift.py, Galski & Orlando Eq 1
D_CONVENTION = ("D is the ground-track drift at the equator, Galski & Orlando Eq 1: D = a_e [ΔΩ + Δu / (N + P/Q)], "
                "the node and argument-of-latitude offsets from the reference orbit. D > 0: the equator crossing is "
                "east of the reference ground track. Drag lowers a below the reference, the satellite runs ahead and "
                "D grows eastward; a burn raising a turns it back west.")
UNKNOWN_OBJECT_ID = "UNKNOWN"  # the schema's default object_id (no COSPAR id given)

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:2em auto;max-width:1150px;color:#1b1f24;
padding:0 1em}
h1{font-size:1.5em;margin-bottom:.2em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #d0d7de}
table{border-collapse:collapse;font-size:.88em}td,th{border:1px solid #d0d7de;padding:3px 7px;text-align:right}
th{background:#f3f5f7}td.l,th.l{text-align:left}.status{display:inline-block;padding:2px 9px;border-radius:10px;
font-weight:600;color:#fff}.optimal{background:#1a7f37}.degraded{background:#9a6700}.infeasible,.numerical,
.invalid-input,.limit{background:#cf222e}pre{background:#f6f8fa;padding:.8em;overflow:auto;font-size:.8em;
white-space:pre-wrap;overflow-wrap:anywhere;max-height:40em}details>summary{cursor:pointer}
img{max-width:100%;border:1px solid #d0d7de}.muted{color:#57606a}.convention{font-size:.9em}
"""


# ==================================================================================================
# shared pieces
# ==================================================================================================
@dataclass(frozen=True)
class Curve:
    """One D(t) line of the drift figure (days, metres)."""

    label: str
    t_days: Sequence[float]
    drift_m: Sequence[float]
    color: str = "#0969da"
    lw: float = 1.3
    ls: str = "-"
    alpha: float = 1.0
    zorder: float = 2.0  # higher is drawn on top
    style: str = "solid line"  # how the caption describes it


def band_label(band_m: tuple[float, float], what: str = "dead-band") -> str:
    lo, hi = band_m
    return f"{what} ±{hi:g} m" if lo == -hi else f"{what} [{lo:g}, {hi:g}] m"


def drift_figure(curves: Sequence[Curve], band_m: tuple[float, float], maneuver_days: Sequence[float],
                 propellant_kg: Sequence[float], horizon_days: float, title: str, xlabel: str,
                 fuel_budget_kg: float | None = None, limits_m: tuple[float, float] | None = None,
                 residuals: Sequence[Curve] = ()) -> Figure:
    """The reports' figure (Agg canvas: thread-safe, no display): D(t) curves against the band (and the
    control limits, when they differ from it) with the maneuver epochs, each in the legend; the
    ``residuals`` (e.g. estimate − truth, metres) in a panel of their own; the cumulative propellant
    (``propellant_kg`` per maneuver) below."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n_rows = 3 if residuals else 2
    fig = Figure(figsize=(10.5, 8.0 if residuals else 6.2), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, 1, sharex=True,
                        gridspec_kw={"height_ratios": [2.2, 1, 1] if residuals else [2.2, 1]})
    ax1, ax2 = axes[0], axes[-1]
    lo, hi = band_m
    for c in curves:
        ax1.plot(list(c.t_days), [d / 1e3 for d in c.drift_m], color=c.color, lw=c.lw, ls=c.ls, label=c.label,
                 alpha=c.alpha, zorder=c.zorder)
    ax1.set_title(title, fontsize=9, loc="left")
    ax1.axhline(hi / 1e3, color="#cf222e", ls="--", lw=1, label=band_label(band_m), zorder=1)
    ax1.axhline(lo / 1e3, color="#cf222e", ls="--", lw=1, zorder=1)
    if limits_m is not None and tuple(sorted(limits_m)) != (lo, hi):
        l_lo, l_hi = sorted(limits_m)
        ax1.axhline(l_hi / 1e3, color="#9a6700", ls=":", lw=1, label=band_label((l_lo, l_hi), "control limits"),
                    zorder=1)
        ax1.axhline(l_lo / 1e3, color="#9a6700", ls=":", lw=1, zorder=1)
    for k, t in enumerate(maneuver_days):
        ax1.axvline(t, color="#8c959f", lw=0.6, alpha=0.7, label="maneuver" if k == 0 else None, zorder=0)
    ax1.set_ylabel("D at the equator [km]\n(> 0: east of the reference)")
    ax1.legend(loc="upper right", fontsize=8)
    ax1.grid(alpha=0.3)
    if residuals:
        ax_r = axes[1]
        for c in residuals:
            ax_r.plot(list(c.t_days), list(c.drift_m), color=c.color, lw=c.lw, ls=c.ls, label=c.label,
                      alpha=c.alpha, zorder=c.zorder)
        ax_r.axhline(0.0, color="#57606a", lw=0.6, zorder=1)
        ax_r.set_ylabel("minus truth D [m]")
        ax_r.legend(loc="upper right", fontsize=8)
        ax_r.grid(alpha=0.3)
    cum = 0.0
    xs, ys = [0.0], [0.0]
    for t, dm in zip(maneuver_days, propellant_kg, strict=True):
        xs += [t, t]
        ys += [cum, cum + dm]
        cum += dm
    xs.append(horizon_days)
    ys.append(cum)
    ax2.plot(xs, ys, color="#8250df", lw=1.3, label="propellant used")
    if fuel_budget_kg is not None:
        ax2.axhline(fuel_budget_kg, color="#cf222e", ls="--", lw=1, label="fuel budget")
    ax2.set_ylabel("propellant [kg]")
    ax2.set_xlabel(xlabel)
    ax2.legend(loc="upper left", fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def figure_png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def drift_figure_png(curves: Sequence[Curve], band_m: tuple[float, float], maneuver_days: Sequence[float],
                     propellant_kg: Sequence[float], horizon_days: float, title: str, xlabel: str,
                     fuel_budget_kg: float | None = None, limits_m: tuple[float, float] | None = None,
                     residuals: Sequence[Curve] = ()) -> bytes:
    """:func:`drift_figure` as PNG bytes."""
    return figure_png(drift_figure(curves, band_m, maneuver_days, propellant_kg, horizon_days, title, xlabel,
                                   fuel_budget_kg, limits_m, residuals))


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _row(cells: list[Any], left: tuple[int, ...] = ()) -> str:
    return "<tr>" + "".join(f"<td class='l'>{_e(c)}</td>" if i in left else f"<td>{_e(c)}</td>"
                            for i, c in enumerate(cells)) + "</tr>"


def _fmt(x: float | None, spec: str) -> str:
    return "—" if x is None else format(x, spec)


def _figures_table(rows: Iterable[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th class='l'>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in rows)
    return f"<table id=\"fuel\">{body}</table>"


def _maneuver_table(head: Sequence[str], rows: Sequence[str], empty: str) -> str:
    body = "".join(rows) or f"<tr><td class='l' colspan='{len(head)}'>{_e(empty)}</td></tr>"
    return (f"<table id=\"maneuvers\"><thead><tr>{''.join(f'<th>{_e(h)}</th>' for h in head)}</tr></thead>"
            f"<tbody>{body}</tbody></table>")


def _figure(png: bytes, alt: str, curves: Sequence[tuple[str, str]]) -> str:
    """The embedded PNG and a caption naming each D(t) curve and where it comes from."""
    items = "; ".join(f"<b>{_e(name)}</b>: {_e(source)}" for name, source in curves) or "no D(t) curve"
    return (f"<img id=\"drift-plot\" alt=\"{_e(alt)}\" src=\"data:image/png;base64,{base64.b64encode(png).decode()}\">"
            f"<p class=\"muted\" id=\"drift-caption\">{items}</p>")


def _page(title: str, body: str) -> str:
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{_e(title)}</title>
<style>{_CSS}</style></head><body>
{body}
</body></html>
"""


def _json_block(obj: Any, elem_id: str, summary: str = "") -> str:
    """A JSON block folded under ``summary`` (a collapsible ``<details>``; long lines wrap, never run off)."""
    text = _e(json.dumps(obj, indent=2, sort_keys=True, default=str))
    keys = ", ".join(str(k) for k in obj) if isinstance(obj, dict) else ""
    head = summary or (f"{elem_id}: {keys}" if keys else elem_id)
    return (f"<details id=\"{elem_id}-details\"><summary class=\"muted\">{_e(head)}</summary>"
            f"<pre id=\"{elem_id}\">{text}</pre></details>")


def satellite_text(name: str, object_id: str | None = None) -> str:
    """The satellite as a page names it: its name, and its object id only when one is known."""
    oid = (object_id or "").strip()
    if not oid or oid.upper() == UNKNOWN_OBJECT_ID:
        return name
    return f"{name} (object id {oid})"


def _convention() -> str:
    return f"<p class=\"muted convention\" id=\"d-convention\">{_e(D_CONVENTION)}</p>"


def closed_loop_section(loops: Sequence[tuple[str, dict[str, Any], str]], deadband_m: float) -> str:
    """``make run``'s closed-loop comparison (law, summary, PNG path of its drift plot): a table with units,
    the time outside the band in days, and the plots."""
    cols: list[tuple[str, str, Any]] = [
        ("maneuvers", "maneuver_count", lambda v: f"{int(v)}"),
        ("total Δa [m]", "total_delta_a_m", lambda v: f"{float(v):.1f}"),
        ("total ΔV [m/s]", "total_dv_mps", lambda v: f"{float(v):.4f}"),
        ("propellant [kg]", "propellant_kg", lambda v: f"{float(v):.3f}"),
        ("max D [m]", "max_drift_m", lambda v: f"{float(v):.0f}"),
        ("min D [m]", "min_drift_m", lambda v: f"{float(v):.0f}"),
        (f"time outside ±{deadband_m:g} m [days]", "time_outside_band_s", lambda v: f"{float(v) / 86400.0:.2f}"),
        ("wall time [s]", "wall_s", lambda v: f"{float(v):.0f}"),
    ]
    head = "".join(f"<th>{_e(h)}</th>" for h, key, _ in cols)
    rows = "".join(
        "<tr><td class='l'>" + _e(law) + "</td>"
        + "".join(f"<td>{_e('—' if s.get(key) is None else fmt(s[key]))}</td>" for _, key, fmt in cols)
        + "</tr>" for law, s, _ in loops)
    imgs = "".join(
        f"<p><img alt='closed loop {_e(law)}' src='data:image/png;base64,"
        f"{base64.b64encode(Path(png).read_bytes()).decode('ascii')}'></p>" for law, _, png in loops)
    return (f"<h2>Closed-loop verification and comparison with the Galski law (±{deadband_m:g} m)</h2>"
            "<p class='muted'>Truth: Cowell, J2..J6, NRLMSIS 2.1 drag, Sun and Moon; GPS fixes with systematic "
            "steps, bias-extended Kalman navigator; seed 1.</p>"
            f"<table id=\"closed-loop\"><tr><th class='l'>law</th>{head}</tr>{rows}</table>{_convention()}{imgs}")


# ==================================================================================================
# the plan report
# ==================================================================================================
def _verification_curve(plan: PlanResponse) -> Curve | None:
    series = plan.verification.summary.get(SERIES_KEY)
    if not isinstance(series, dict):
        return None
    t, d = series.get("t_days"), series.get("drift_m")
    if not (isinstance(t, list) and isinstance(d, list) and t and len(t) == len(d)):
        return None
    return Curve("open-loop truth D (verification)", t, d, color="#bc4c00", lw=1.0, ls="-")


def drift_plot_png(plan: PlanResponse) -> bytes:
    """The plan report's figure as PNG bytes."""
    curves: list[Curve] = []
    if plan.prediction is not None and plan.prediction.t_days:
        p = plan.prediction
        curves.append(Curve("predicted D", p.t_days, p.drift_m))
        title = f"ground track D predicted by the {p.model.split(' (')[0]}"
    else:
        title = "no drift prediction in this plan (maneuver epochs only)"
    ver = _verification_curve(plan)
    if ver is not None:
        curves.append(ver)
        title += "; open-loop truth check of the burns"
    return drift_figure_png(curves, plan.deadband_m, [m.reference_epoch_s / 86400.0 for m in plan.maneuvers],
                            [m.propellant_kg for m in plan.maneuvers], plan.summary.horizon_days, title,
                            f"days since {plan.initial_state.epoch.isoformat()}", plan.summary.fuel_budget_kg)


def _plan_curve_sources(plan: PlanResponse) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    if plan.prediction is not None and plan.prediction.t_days:
        out.append(("predicted D", plan.prediction.model))
    if _verification_curve(plan) is not None:
        out.append(("open-loop truth D (verification)", plan.verification.method))
    return out


def render_report(plan: PlanResponse) -> str:
    """The complete HTML page of a plan (UTF-8 text)."""
    s = plan.summary
    fuel = [
        ("maneuvers", f"{s.maneuver_count}"),
        ("total ΔV", f"{s.total_dv_mps:.4f} m/s"),
        ("propellant", f"{s.propellant_kg:.4f} kg"),
        ("initial mass", f"{s.initial_mass_kg:.3f} kg"),
        ("final mass", f"{s.final_mass_kg:.3f} kg"),
        ("fuel budget", "none given" if s.fuel_budget_kg is None else f"{s.fuel_budget_kg:.3f} kg"),
        ("fuel remaining", "—" if s.fuel_remaining_kg is None else f"{s.fuel_remaining_kg:.3f} kg"),
        ("total Δa", f"{s.total_delta_a_m:.2f} m"),
        ("horizon", f"{s.horizon_days:g} days"),
        ("dead-band", f"[{plan.deadband_m[0]:g}, {plan.deadband_m[1]:g}] m"),
    ]
    if plan.prediction is not None:
        p = plan.prediction
        fuel += [("predicted D range", f"[{p.min_drift_m:.1f}, {p.max_drift_m:.1f}] m"),
                 ("predicted inside band", "yes" if p.inside_band else f"no ({p.days_outside_band:.2f} days out)")]
    head = ["#", "reference epoch (UTC)", "ignitions (UTC) and durations", "kind", "Δa [m]", "Δe_x", "Δe_y",
            "ΔV1 [mm/s]", "u1 [deg]", "ΔV2 [mm/s]", "u2 [deg]", "propellant [g]", "mass after [kg]", "reason"]

    def ignitions(m: Any) -> str:
        return "; ".join(f"{b.ignition_epoch.strftime('%Y-%m-%d %H:%M:%S')} ({b.duration_s:.1f} s)" for b in m.burns)

    man_rows = [_row([
        m.index, m.reference_epoch.strftime("%Y-%m-%d %H:%M:%S"), ignitions(m), m.kind, f"{m.delta_a_m:.2f}",
        f"{m.delta_ex:.2e}", f"{m.delta_ey:.2e}", f"{m.dv1_mps * 1e3:.2f}", f"{m.u1_deg:.1f}", f"{m.dv2_mps * 1e3:.2f}",
        f"{m.u2_deg:.1f}", f"{m.propellant_kg * 1e3:.2f}", f"{m.mass_after_kg:.3f}", m.reason],
        left=(1, 2, 3, 13)) for m in plan.maneuvers]
    inf = ""
    if plan.infeasibility is not None:
        i = plan.infeasibility
        inf = (f"<h2>Infeasibility</h2><p><b>{_e(i.constraint)}</b> at {_e(_fmt(i.epoch_s / 86400.0, '.2f'))} days: "
               f"short by {_e(f'{i.shortfall:.4g}')} {_e(i.unit)}. {_e(i.message)}</p>")
    v = plan.verification
    shown = {k: val for k, val in v.summary.items() if k not in (SERIES_KEY, "ltdn_series")}
    ver = (f"<p><b>{_e(v.status)}</b> ({_e(v.method)}). {_e(v.message)}</p>"
           + (f"<pre>{_e(json.dumps(shown, indent=2))}</pre>" if shown else ""))
    r = plan.rehearsal
    r_fig = {k: getattr(r, k) for k in ("seed", "maneuver_count", "propellant_kg", "total_dv_mps", "min_drift_m",
                                         "max_drift_m", "wall_s") if getattr(r, k) is not None}
    if r.time_outside_band_s is not None:
        r_fig["days_outside_band"] = r.time_outside_band_s / 86400.0
    rehearsal = (f"<p><b>{_e(r.status)}</b> ({_e(r.method)}). {_e(r.message)}</p>"
                 + (f"<pre>{_e(json.dumps(r_fig, indent=2))}</pre>" if r_fig else ""))
    body = f"""<h1>Ground-track maintenance plan <code>{_e(plan.id)}</code></h1>
<p><span class="status {_e(plan.status)}">{_e(plan.status)}</span> truth check <b>{_e(v.status)}</b>,
closed-loop rehearsal <b>{_e(plan.rehearsal.status)}</b>; strategy <b>{_e(plan.strategy)}</b>,
satellite <b id="satellite">{_e(satellite_text(plan.satellite.name, plan.satellite.object_id))}</b>,
epoch {_e(plan.initial_state.epoch.isoformat())},
created {_e(plan.created.isoformat())}</p>
<p>{_e(plan.message)}</p>
<h2>Fuel</h2>{_figures_table(fuel)}
<h2>Drift</h2>
{_figure(drift_plot_png(plan), "ground-track drift of the plan against the dead-band, and cumulative propellant",
         _plan_curve_sources(plan))}
{_convention()}
<h2>Maneuvers</h2>
{_maneuver_table(head, man_rows, "no maneuver in the horizon")}
{inf}
<h2>Verification</h2>{ver}
<h2>Closed-loop rehearsal</h2>{rehearsal}
<h2>Provenance</h2>{_json_block(plan.provenance, "provenance")}
<h2>Request</h2>{_json_block(plan.request.model_dump(mode="json"), "request", "request body")}"""
    return _page(f"trackkeeper plan {plan.id}", body)


def write_report(plan: PlanResponse, path: str | Path) -> Path:
    """Write :func:`render_report` to ``path`` (what ``trackkeeper plan --report out.html`` calls)."""
    p = Path(path)
    p.write_text(render_report(plan), encoding="utf-8")
    return p


# ==================================================================================================
# the closed-loop simulation report
# ==================================================================================================
def _finite_list(xs: Any) -> list[float]:
    return [float(x) if math.isfinite(float(x)) else math.nan for x in xs]


def _has_values(xs: Sequence[float]) -> bool:
    return any(math.isfinite(x) for x in xs)


def simulation_curves(res: SimulationResult) -> tuple[list[Curve], list[Curve]]:
    """The D(t) curves of a closed-loop page and their residuals against the truth (metres).

    The truth goes underneath, wide and translucent; the estimated D (what the controller saw, one-orbit mean)
    and the controller's own smoothed D (where it exposes one) are drawn over it, thinner and in other styles,
    so neither is hidden by the truth."""
    rec = res.series
    t_days = [float(t) / 86400.0 for t in rec.t_s]
    truth = _finite_list(rec.true_drift_m)
    curves = [Curve("truth D (one-orbit mean)", t_days, truth, color="#0969da", lw=3.0, alpha=0.4, zorder=2,
                    style="wide translucent blue line, underneath")]
    residuals: list[Curve] = []
    est = _finite_list(rec.est_drift_avg_m)
    if res.config.navigation and _has_values(est):
        curves.append(Curve("estimated D (one-orbit mean, what the controller saw)", t_days, est, color="#bc4c00",
                            lw=1.0, zorder=3, style="thin orange line, over the truth"))
        residuals.append(Curve("estimated − truth", t_days, [e - x for e, x in zip(est, truth, strict=True)],
                               color="#bc4c00", lw=0.9, zorder=3, style="thin orange line"))
    smooth = _finite_list(rec.smoothed_drift_m)
    if _has_values(smooth):
        curves.append(Curve("controller's smoothed D", t_days, smooth, color="#1a7f37", lw=1.0, ls="--", zorder=4,
                            style="dashed green line, on top"))
        residuals.append(Curve("smoothed − truth", t_days, [e - x for e, x in zip(smooth, truth, strict=True)],
                               color="#1a7f37", lw=0.9, ls="--", zorder=4, style="dashed green line"))
    return curves, residuals


def simulation_figure(res: SimulationResult, title: str, limits_m: tuple[float, float]) -> Figure:
    """The closed-loop page's figure (see :func:`simulation_curves`): the requirement band ±``deadband_m`` and
    the controller's ``limits_m`` (when they differ) both in the legend."""
    curves, residuals = simulation_curves(res)
    band = (-float(res.config.deadband_m), float(res.config.deadband_m))
    mans = res.maneuvers
    epoch = str(res.provenance.get("epoch", ""))
    return drift_figure(curves, band, [m.t_exec_s / 86400.0 for m in mans], [m.propellant_kg for m in mans],
                        res.config.days, f"closed loop: {title}", f"days since {epoch}", limits_m=limits_m,
                        residuals=residuals)


def render_simulation_report(res: SimulationResult, title: str, limits_m: tuple[float, float]) -> str:
    """The complete HTML page of a closed-loop run (``analytics.closed_loop.SimulationResult``).

    ``limits_m`` are the controller's control limits; the band drawn and the summary's
    ``time_outside_band_s`` are the run's requirement band (``config.deadband_m``)."""
    s = res.summary
    curves, residuals = simulation_curves(res)
    epoch = str(res.provenance.get("epoch", ""))
    mans = res.maneuvers
    png = figure_png(simulation_figure(res, title, limits_m))
    final = float(s["final_mass_kg"])
    figures = [
        ("maneuvers", f"{s['maneuver_count']}"),
        ("total ΔV (executed)", f"{s['total_dv_mps']:.4f} m/s"),
        ("propellant", f"{s['propellant_kg']:.4f} kg"),
        ("initial mass", f"{final + float(s['propellant_kg']):.3f} kg"),
        ("final mass", f"{final:.3f} kg"),
        ("total Δa commanded", f"{s['total_delta_a_m']:.2f} m"),
        ("days", f"{res.config.days:g}"),
        ("dead-band (requirement)", f"±{res.config.deadband_m:g} m"),
        ("control limits", f"[{limits_m[0]:g}, {limits_m[1]:g}] m"),
        ("truth D range", f"[{s['min_drift_m']:.1f}, {s['max_drift_m']:.1f}] m"),
        (f"time outside ±{res.config.deadband_m:g} m", f"{float(s['time_outside_band_s']) / 86400.0:.2f} days"),
        ("commands rejected / unexecuted", f"{s['rejected_commands']} / {s['unexecuted_commands']}"),
        ("navigation position RMS", f"{float(s['nav_position_rms_m']):.2f} m"),
        ("wall time", f"{float(s['wall_s']):.1f} s"),
    ]
    head = ["#", "commanded (day)", "executed (UTC)", "kind", "Δa commanded [m]", "Δa realised [m]",
            "ΔV commanded [mm/s]", "ΔV executed [mm/s]", "impulses", "propellant [g]", "reason"]
    t0 = datetime.fromisoformat(epoch) if epoch else None
    rows = [_row([
        k, f"{m.t_command_s / 86400.0:.4f}",
        (t0 + timedelta(seconds=m.t_exec_s)).strftime("%Y-%m-%d %H:%M:%S") if t0 else f"{m.t_exec_s:.0f} s",
        m.kind, f"{m.delta_a_cmd_m:.2f}", f"{m.realised_delta_a_m:.2f}", f"{m.dv_cmd_mps * 1e3:.3f}",
        f"{m.dv_exec_mps * 1e3:.3f}", m.n_impulses, f"{m.propellant_kg * 1e3:.3f}", m.reason], left=(2, 3, 10))
        for k, m in enumerate(mans)]
    source = f"analytics.closed_loop.simulate record, every {res.config.record_interval_s:g} s"
    sources = [(c.label, f"{c.style}; {source}") for c in curves]
    sources += [(c.label, f"{c.style}, middle panel, metres") for c in residuals]
    sat = satellite_text(str(res.provenance.get("satellite", "")), res.provenance.get("object_id"))
    body = f"""<h1>Closed-loop simulation: {_e(title)}</h1>
<p>controller <b>{_e(res.controller_name)}</b>, satellite <b id="satellite">{_e(sat)}</b>,
epoch {_e(epoch)}, {_e(f"{res.config.days:g}")} days, seed {_e(res.config.seed)},
navigation {_e("GPS + navigator" if res.config.navigation else "noise-free (controller sees the truth)")}</p>
<p class="muted">{_e(res.provenance.get("evaluation", ""))}</p>
<h2>Fuel</h2>{_figures_table(figures)}
<h2>Drift</h2>
{_figure(png, "truth, estimated and smoothed ground-track drift against the dead-band and the control limits, "
              "their differences from the truth, and cumulative propellant", sources)}
{_convention()}
<h2>Maneuvers</h2>
{_maneuver_table(head, rows, "no maneuver executed")}
<h2>Provenance</h2>{_json_block(res.provenance, "provenance")}"""
    return _page(f"trackkeeper closed loop {title}", body)


def write_simulation_report(res: SimulationResult, path: str | Path, title: str,
                            limits_m: tuple[float, float]) -> Path:
    """Write :func:`render_simulation_report` to ``path`` (``trackkeeper simulate --report out.html``)."""
    p = Path(path)
    p.write_text(render_simulation_report(res, title, limits_m), encoding="utf-8")
    return p
