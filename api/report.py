"""The HTML report of a plan: one self-contained page (no scripts, no external resources).

Contents: status and message; the fuel figures (maneuver count, total ΔV, propellant, masses, budget);
the drift plot (PNG rendered with matplotlib's Agg canvas, embedded as base64): the predicted ground
track D against the dead-band with the maneuver epochs, and the cumulative propellant; the maneuver
table; the infeasibility (if any); the verification; the provenance and the request.
"""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path
from typing import Any

from api.schemas import PlanResponse

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:2em auto;max-width:1150px;color:#1b1f24;
padding:0 1em}
h1{font-size:1.5em;margin-bottom:.2em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #d0d7de}
table{border-collapse:collapse;font-size:.88em}td,th{border:1px solid #d0d7de;padding:3px 7px;text-align:right}
th{background:#f3f5f7}td.l,th.l{text-align:left}.status{display:inline-block;padding:2px 9px;border-radius:10px;
font-weight:600;color:#fff}.optimal{background:#1a7f37}.degraded{background:#9a6700}.infeasible,.numerical,
.invalid-input,.limit{background:#cf222e}pre{background:#f6f8fa;padding:.8em;overflow:auto;font-size:.8em}
img{max-width:100%;border:1px solid #d0d7de}.muted{color:#57606a}
"""


def drift_plot_png(plan: PlanResponse) -> bytes:
    """The report's figure as PNG bytes (Agg canvas: thread-safe, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.5, 6.2), dpi=100)
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    lo, hi = plan.deadband_m
    man_days = [m.epoch_s / 86400.0 for m in plan.maneuvers]
    if plan.prediction is not None and plan.prediction.t_days:
        p = plan.prediction
        ax1.plot(p.t_days, [d / 1e3 for d in p.drift_m], color="#0969da", lw=1.3, label="predicted D")
        ax1.set_title(f"ground track D predicted by the {p.model.split(' (')[0]}", fontsize=9, loc="left")
    else:
        ax1.set_title("no drift prediction in this plan (maneuver epochs only)", fontsize=9, loc="left")
    ax1.axhline(hi / 1e3, color="#cf222e", ls="--", lw=1, label="dead-band")
    ax1.axhline(lo / 1e3, color="#cf222e", ls="--", lw=1)
    for k, t in enumerate(man_days):
        ax1.axvline(t, color="#8c959f", lw=0.6, alpha=0.7, label="maneuver" if k == 0 else None)
    ax1.set_ylabel("D at the equator [km]")
    ax1.legend(loc="upper right", fontsize=8)
    ax1.grid(alpha=0.3)
    cum = 0.0
    xs, ys = [0.0], [0.0]
    for m in plan.maneuvers:
        xs += [m.epoch_s / 86400.0, m.epoch_s / 86400.0]
        ys += [cum, cum + m.propellant_kg]
        cum += m.propellant_kg
    xs.append(plan.summary.horizon_days)
    ys.append(cum)
    ax2.plot(xs, ys, color="#8250df", lw=1.3, label="propellant used")
    if plan.summary.fuel_budget_kg is not None:
        ax2.axhline(plan.summary.fuel_budget_kg, color="#cf222e", ls="--", lw=1, label="fuel budget")
    ax2.set_ylabel("propellant [kg]")
    ax2.set_xlabel(f"days since {plan.initial_state.epoch.isoformat()}")
    ax2.legend(loc="upper left", fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _row(cells: list[Any], left: tuple[int, ...] = ()) -> str:
    return "<tr>" + "".join(f"<td class='l'>{_e(c)}</td>" if i in left else f"<td>{_e(c)}</td>"
                            for i, c in enumerate(cells)) + "</tr>"


def _fmt(x: float | None, spec: str) -> str:
    return "—" if x is None else format(x, spec)


def render_report(plan: PlanResponse) -> str:
    """The complete HTML page (UTF-8 text)."""
    s = plan.summary
    png = base64.b64encode(drift_plot_png(plan)).decode("ascii")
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
    fuel_rows = "".join(f"<tr><th class='l'>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in fuel)
    head = ["#", "epoch (UTC)", "kind", "Δa [m]", "Δe_x", "Δe_y", "ΔV1 [mm/s]", "u1 [deg]", "ΔV2 [mm/s]",
            "u2 [deg]", "propellant [g]", "mass after [kg]", "reason"]
    man_rows = "".join(_row([
        m.index, m.epoch.strftime("%Y-%m-%d %H:%M:%S"), m.kind, f"{m.delta_a_m:.2f}", f"{m.delta_ex:.2e}",
        f"{m.delta_ey:.2e}", f"{m.dv1_mps * 1e3:.2f}", f"{m.u1_deg:.1f}", f"{m.dv2_mps * 1e3:.2f}", f"{m.u2_deg:.1f}",
        f"{m.propellant_kg * 1e3:.2f}", f"{m.mass_after_kg:.3f}", m.reason], left=(1, 2, 12)) for m in plan.maneuvers)
    if not plan.maneuvers:
        man_rows = f"<tr><td class='l' colspan='{len(head)}'>no maneuver in the horizon</td></tr>"
    inf = ""
    if plan.infeasibility is not None:
        i = plan.infeasibility
        inf = (f"<h2>Infeasibility</h2><p><b>{_e(i.constraint)}</b> at {_e(_fmt(i.epoch_s / 86400.0, '.2f'))} days: "
               f"short by {_e(f'{i.shortfall:.4g}')} {_e(i.unit)}. {_e(i.message)}</p>")
    v = plan.verification
    ver = (f"<p><b>{_e(v.status)}</b> ({_e(v.method)}). {_e(v.message)}</p>"
           + (f"<pre>{_e(json.dumps(v.summary, indent=2))}</pre>" if v.summary else ""))
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>trackkeeper plan {_e(plan.id)}</title>
<style>{_CSS}</style></head><body>
<h1>Ground-track maintenance plan <code>{_e(plan.id)}</code></h1>
<p><span class="status {_e(plan.status)}">{_e(plan.status)}</span> strategy <b>{_e(plan.strategy)}</b>,
satellite <b>{_e(plan.satellite.name)}</b> ({_e(plan.satellite.object_id)}),
epoch {_e(plan.initial_state.epoch.isoformat())},
created {_e(plan.created.isoformat())}</p>
<p>{_e(plan.message)}</p>
<h2>Fuel</h2><table id="fuel">{fuel_rows}</table>
<h2>Drift</h2>
<img id="drift-plot" alt="predicted ground-track drift against the dead-band, and cumulative propellant"
 src="data:image/png;base64,{png}">
<h2>Maneuvers</h2>
<table id="maneuvers"><thead><tr>{"".join(f"<th>{_e(h)}</th>" for h in head)}</tr></thead>
<tbody>{man_rows}</tbody></table>
{inf}
<h2>Verification</h2>{ver}
<h2>Provenance</h2><pre id="provenance">{_e(json.dumps(plan.provenance, indent=2, sort_keys=True))}</pre>
<h2>Request</h2><details><summary class="muted">request body</summary>
<pre>{_e(json.dumps(plan.request.model_dump(mode="json"), indent=2))}</pre></details>
</body></html>
"""


def write_report(plan: PlanResponse, path: str | Path) -> Path:
    """Write :func:`render_report` to ``path`` (what ``trackkeeper plan --report out.html`` calls)."""
    p = Path(path)
    p.write_text(render_report(plan), encoding="utf-8")
    return p
