"""analytics.scenario: the control margin and the mission end reach the controllers, bad values are named."""

from __future__ import annotations

import math
from dataclasses import replace
from datetime import UTC, datetime

import pytest

from analytics.scenario import Scenario, build_controller
from models.errors import InputError
from models.reference import design_reference
from planner.ddot import ConstantDdot

REF = design_reference(14, 9, 26, 10.5)
DDOT = ConstantDdot(7.4e-9)


def test_control_margin_moves_every_law_inside_the_band() -> None:
    """The law's limits are ±(deadband − margin); the evaluation band (SimulationConfig) stays ±deadband."""
    g = build_controller(Scenario(law="galski", deadband_m=3900.0, control_margin_m=300.0), REF, DDOT)
    assert (g.settings.d_min_m, g.settings.d_max_m) == (-3600.0, 3600.0)
    m = build_controller(Scenario(law="nlp-mpc", deadband_m=100.0, control_margin_m=20.0, days=30.0), REF, DDOT)
    assert (m.settings.d_min_m, m.settings.d_max_m) == (-80.0, 80.0)
    assert m.settings.mission_end_s is None


def test_mission_end_known_tells_nlp_mpc_the_end_of_the_run() -> None:
    m = build_controller(Scenario(law="nlp-mpc", days=30.0, mission_end_known=True), REF, DDOT)
    assert m.settings.mission_end_s == 30.0 * 86400.0


@pytest.mark.parametrize("margin", [-1.0, 50.0, 80.0, math.nan])
def test_control_margin_outside_half_the_band_is_refused(margin: float) -> None:
    with pytest.raises(InputError, match=r"control_margin_m: .* is outside \[0, 50\) m"):
        Scenario(deadband_m=100.0, control_margin_m=margin)


def test_nlp_mpc_told_the_execution_error_keeps_a_reserve_for_it() -> None:
    """An overburn by a fraction s of the Ḋ jump deepens the next minimum of an arc across the band W by
    W((1 + 2s)² − 1) ≈ 4 s W (the parabola's depth Ḋ+²/2D'' with Ḋ+ = √(2 D'' W)). The rehearsal tells nlp-mpc the
    1-σ magnitude error, and arcs after a burn keep RESERVE_PER_SIGMA σ of W above D_min (2 σ of that depth); not
    told, the reserve stays the controller's default hysteresis."""
    from analytics.scenario import MAX_RESERVE_FRACTION, RESERVE_PER_SIGMA, ddot_model, load_profile
    from planner.mpc import MpcSettings

    w, c, s = 7800.0, 69.0 / 86400.0**2, 0.02
    v_post = math.sqrt(2.0 * c * w)
    deeper = ((1.0 + 2.0 * s) * v_post) ** 2 / (2.0 * c) - w
    assert deeper == pytest.approx(4.0 * s * w, rel=0.05)
    assert RESERVE_PER_SIGMA * s * w == pytest.approx(2.0 * 4.0 * s * w)
    epoch = datetime(2001, 1, 1, tzinfo=UTC)
    base = Scenario(law="nlp-mpc", days=5.0, magnitude_error_pct=2.0)
    ref = base.ref
    ddot = ddot_model(base.ddot, load_profile("moderate", epoch, 5.0), base.sat, ref, epoch, 5.0)
    told = build_controller(replace(base, execution_reserve=True), ref, ddot)
    untold = build_controller(base, ref, ddot)
    assert told.settings.hysteresis_fraction == pytest.approx(RESERVE_PER_SIGMA * s)  # type: ignore[attr-defined]
    assert untold.settings.hysteresis_fraction == MpcSettings.hysteresis_fraction  # type: ignore[attr-defined]
    wild = build_controller(replace(base, execution_reserve=True, magnitude_error_pct=20.0), ref, ddot)
    assert wild.settings.hysteresis_fraction == MAX_RESERVE_FRACTION  # type: ignore[attr-defined]


def test_nlp_mpc_on_a_perfect_forecast_learns_no_bias_before_its_harmonic_is_observable() -> None:
    """Closed loop on the truth (Cowell, NRLMSIS on the moderate profile, GPS and the navigator), the controller's
    forecast the truth's own profile: the learnt D'' bias must stay near none (reference: the mean-element D''
    model is within 1 % of the truth's, README). Before HARMONIC_CHI2 the 27-day harmonic was fitted from the first
    days, where its cos/sin columns are nearly collinear with the ratio: on day 9 the plan used a ratio of 1.17, its
    first burn was 7 % too large and a lowering burn followed a week later (11 burns a year, bound 10)."""
    from analytics.closed_loop import SimulationConfig, simulate
    from analytics.scenario import ddot_model, scenario_inputs

    sc = Scenario(law="nlp-mpc", profile="moderate", deadband_m=3900.0, days=365.0, navigation=True, seed=1)
    sat, ref, epoch, truth, forecast = scenario_inputs(sc)
    ctl = build_controller(sc, ref, ddot_model(sc.ddot, forecast, sat, ref, epoch, sc.days))
    simulate(SimulationConfig(days=10.5, deadband_m=3900.0, navigation=True, seed=1), ctl, truth, sat, ref, epoch,
             forecast_profile=forecast)
    ratios = [d.ddot_ratio for d in ctl.decisions]  # type: ignore[attr-defined]
    assert len(ratios) > 10 and len(ctl.ratio_samples) >= 5  # type: ignore[attr-defined]
    # measured: 5.7 % at most (the ratio alone, from a few samples of ±5 % scatter); 18.6 % with the harmonic fitted
    assert max(abs(r - 1.0) for r in ratios) < 0.1, max(abs(r - 1.0) for r in ratios)
