"""analytics.scenario: the control margin and the mission end reach the controllers, bad values are named."""

from __future__ import annotations

import math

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
