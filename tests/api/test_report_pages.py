"""What the report pages show a reader (issue 17): the estimated and smoothed D are not hidden under the truth
(drawn over it, in other styles, with their difference from the truth in metres); the dead-band is in every
drift legend, closed loops included; times outside the band in days with the unit; the provenance folded and
wrapped, not running off the page; the satellite named without a placeholder object id; D's sign convention
stated as Galski & Orlando Eq 1 defines it (models/drift.py: D > 0 east of the reference, growing under drag).

The closed loop is a real two-day run of ``analytics.closed_loop.simulate`` (exponential drag, GPS and the
navigator) with a controller that never burns but exposes a one-orbit smoothed D; the plan is a short kuga plan
through ``api.service.plan_local``, the path of ``POST /v1/plans``."""

from __future__ import annotations

import html
import math
import re
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from matplotlib.lines import Line2D

from analytics.closed_loop import SimulationConfig, SimulationResult, simulate
from analytics.plots import drift_figure, plot_drift
from api.report import (
    D_CONVENTION,
    closed_loop_section,
    render_report,
    render_simulation_report,
    satellite_text,
    simulation_figure,
)
from api.schemas import PlanRequest, PlanResponse
from api.service import plan_local
from models import spaceweather as sw
from models.propagator import ForceModel
from models.reference import design_reference
from models.satellite import preset
from planner.controller import ManeuverCommand, Observation

EPOCH = datetime(2001, 1, 1, tzinfo=UTC)
REF = design_reference(14, 9, 26, 10.5)
PERIOD_S = 2 * math.pi / REF.u_dot
BAND_M = 3900.0
LIMITS_M = (-3500.0, 3500.0)  # control limits inside the band (a --control-margin-m of 400 m)


class SmoothingOnly:
    """Never commands; its smoothed D is the one-orbit running mean of what it observes (Galski Eq 2's window)."""

    name = "smoothing-only"

    def __init__(self, dt_s: float = 180.0) -> None:
        self.window = int(round(PERIOD_S / dt_s))
        self.raw: list[float] = []
        self.smoothed_drift_m: float | None = None

    def observe(self, obs: Observation) -> ManeuverCommand | None:
        self.raw.append(obs.drift_m)
        if len(self.raw) >= self.window:
            self.smoothed_drift_m = float(np.mean(self.raw[-self.window:]))
        return None

    def notify_executed(self, cmd: ManeuverCommand, t_s: float) -> None:
        pass


@pytest.fixture(scope="module")
def sim() -> SimulationResult:
    cfg = SimulationConfig(days=2.0, deadband_m=BAND_M, force_model=ForceModel(drag="exponential"),
                           navigation=True, seed=3)
    return simulate(cfg, SmoothingOnly(), sw.preset("moderate", EPOCH, 10), preset("cbers"), REF, EPOCH)


@pytest.fixture(scope="module")
def plan() -> PlanResponse:
    res = plan_local(PlanRequest.model_validate({"horizon_days": 20.0, "strategy": "kuga"}))
    return PlanResponse.model_validate({**res.model_dump(), "id": "pln_test", "created": EPOCH,
                                        "request": {"horizon_days": 20.0, "strategy": "kuga"},
                                        "links": {"self": "/v1/plans/pln_test"}})


def _lines(ax: object) -> dict[str, Line2D]:
    return {ln.get_label(): ln for ln in ax.get_lines()}  # type: ignore[attr-defined]


def _legend(ax: object) -> list[str]:
    leg = ax.get_legend()  # type: ignore[attr-defined]
    return [t.get_text() for t in leg.get_texts()]


def _check_estimates_visible(truth: Line2D, over: list[Line2D]) -> None:
    assert truth.get_alpha() is not None and truth.get_alpha() < 1.0  # the truth is translucent ...
    for ln in over:  # ... and everything else is drawn after it, thinner
        assert ln.get_zorder() > truth.get_zorder(), ln.get_label()
        assert ln.get_linewidth() < truth.get_linewidth(), ln.get_label()
    styles = {(ln.get_color(), ln.get_linestyle()) for ln in [truth, *over]}
    assert len(styles) == 1 + len(over)  # each curve in a style of its own


# --------------------------------------------------------------------------------------------------
# the closed-loop page (trackkeeper simulate --report) and plot (simulate --plot, make run)
# --------------------------------------------------------------------------------------------------
def test_simulation_figure_draws_estimates_over_the_truth_and_labels_band_and_limits(sim: SimulationResult) -> None:
    fig = simulation_figure(sim, "test", LIMITS_M)
    ax_d, ax_r = fig.axes[0], fig.axes[1]
    lines = _lines(ax_d)
    truth = lines["truth D (one-orbit mean)"]
    est = lines["estimated D (one-orbit mean, what the controller saw)"]
    smooth = lines["controller's smoothed D"]
    _check_estimates_visible(truth, [est, smooth])
    legend = _legend(ax_d)
    assert "dead-band ±3900 m" in legend and "control limits ±3500 m" in legend
    # the residual panel: estimate - truth in metres, a navigator's size (well under the 100 m GPS sigma)
    resid = _lines(ax_r)["estimated − truth"]
    y = np.asarray(resid.get_ydata(), dtype=float)
    y = y[np.isfinite(y)]
    assert y.size > 10 and float(np.sqrt(np.mean(y**2))) < 50.0


def test_simulation_page_states_days_convention_and_folds_provenance(sim: SimulationResult) -> None:
    page = render_simulation_report(sim, "smoothing-only, moderate, ±3900 m", LIMITS_M)
    assert re.search(r"time outside ±3900 m</th><td>\d+\.\d\d days</td>", page)
    assert "time_outside_band_s" not in page.split('<details id="provenance-details">')[0]
    assert html.escape(D_CONVENTION) in page and "D &gt; 0: the equator crossing is east" in page
    assert re.search(r'<details id="provenance-details"><summary[^>]*>provenance: [^<]+</summary>'
                     r'<pre id="provenance">', page)
    css = page[page.index("<style>"):page.index("</style>")]
    assert "white-space:pre-wrap" in css and "overflow-wrap:anywhere" in css  # long lines wrap
    assert '<b id="satellite">cbers</b>' in page and "UNKNOWN" not in page
    for label in ("truth D (one-orbit mean)", "estimated D", "controller&#x27;s smoothed D", "estimated − truth"):
        assert label in page.split('id="drift-caption"')[1].split("</p>")[0], label  # the caption names each
    assert "<script" not in page and "https://" not in page


def test_plot_drift_layers_and_legend(sim: SimulationResult, tmp_path: Path) -> None:
    fig = drift_figure(sim, limits_m=LIMITS_M)
    lines = _lines(fig.axes[0])
    _check_estimates_visible(lines["true D (orbit mean)"],
                             [lines["estimated D (orbit mean)"], lines["controller smoothed D"]])
    legend = _legend(fig.axes[0])
    assert "dead-band ±3900 m" in legend and any(t.startswith("control limits") for t in legend)
    assert "east" in fig.axes[0].get_ylabel()
    # make run and simulate --plot pass the band itself as the limits: the band once, no duplicate entry
    legend = _legend(drift_figure(sim, limits_m=(-BAND_M, BAND_M)).axes[0])
    assert legend.count("dead-band ±3900 m") == 1 and not any(t.startswith("control limits") for t in legend)
    png = plot_drift(sim, tmp_path / "d.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_make_run_table_shows_days_with_unit(tmp_path: Path) -> None:
    png = tmp_path / "x.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n")
    summary = {"maneuver_count": 10, "total_delta_a_m": 2000.0, "total_dv_mps": 1.04, "propellant_kg": 0.719,
               "max_drift_m": 3955.0, "min_drift_m": -3990.0, "time_outside_band_s": 1439640.0, "wall_s": 120.0}
    section = closed_loop_section([("galski", summary, str(png))], 3900.0)
    assert "time outside ±3900 m [days]" in section
    assert "<td>16.66</td>" in section and "1439640" not in section  # 1439640 s / 86400 s/day
    assert "time_outside_band_s" not in section and "D &gt; 0" in section


# --------------------------------------------------------------------------------------------------
# the plan page (GET /v1/plans/{id}/report, trackkeeper plan --report)
# --------------------------------------------------------------------------------------------------
def test_satellite_named_and_object_id_only_when_known() -> None:
    assert satellite_text("cbers", "UNKNOWN") == "cbers"
    assert satellite_text("cbers", "") == "cbers"
    assert satellite_text("CBERS-4", "2014-079A") == "CBERS-4 (object id 2014-079A)"


def test_plan_page_header_convention_and_provenance(plan: PlanResponse) -> None:
    page = render_report(plan)
    assert '<b id="satellite">cbers</b>' in page and "(UNKNOWN)" not in page
    named = plan.model_copy(update={"satellite": plan.satellite.model_copy(update={"object_id": "2014-079A"})})
    assert '<b id="satellite">cbers (object id 2014-079A)</b>' in render_report(named)
    assert "D &gt; 0: the equator crossing is east of the reference ground track" in page
    assert re.search(r'<details id="provenance-details"><summary[^>]*>provenance: [^<]*versions', page)
    assert '<details id="request-details"><summary class="muted">request body</summary>' in page
