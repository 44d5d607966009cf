"""Kuga's law in closed loop on a synthetic, noise-free exact parabola (Kuga Eqs 7, 11-12)."""

from __future__ import annotations

import math

import pytest

from models.drift import drift_rate_change_per_delta_a
from models.reference import design_reference
from planner.controller import Observation
from planner.ddot import ConstantDdot
from planner.kuga import optimal
from planner.kuga_control import KugaController

REF = design_reference(14, 9, 26, 10.5)
DDOT = 60.0 / 86400.0**2  # m/s^2


def test_boundary_burn_gives_the_optimal_offset_and_reaches_the_far_boundary() -> None:
    ctl = KugaController(REF, ConstantDdot(DDOT), -3900.0, 3900.0, 3 * 3600.0, 6 * 3600.0)
    gain = drift_rate_change_per_delta_a(REF)
    # free drift from D = 0, D-dot = 0: D = DDOT t^2 / 2 reaches 3900 m at t = sqrt(7800 / DDOT)
    t, dt = 0.0, 180.0
    cmd = None
    while cmd is None:
        t += dt
        d = 0.5 * DDOT * t * t
        cmd = ctl.observe(Observation(t, d, 0.0, REF.a_m, 0.0, 0.0, 0.0))
        assert t < 30 * 86400
    d_dot_before = DDOT * t
    law = optimal(DDOT / gain, 7800.0, REF.a_m)
    # the command is the optimal offset minus the current one (the smoothers' lag makes D-dot late)
    assert cmd.delta_a_m == pytest.approx(law.offset_m - d_dot_before / gain, rel=0.03)
    # after the burn: Kuga Eq 7 from the boundary with that offset peaks at the other boundary
    d_dot_after = d_dot_before + gain * cmd.delta_a_m
    d_at_burn = 0.5 * DDOT * t * t
    d_min = d_at_burn - d_dot_after**2 / (2 * DDOT)
    assert d_min == pytest.approx(-3900.0, abs=0.03 * 7800 + abs(d_at_burn - 3900))
    assert math.isfinite(cmd.delta_a_m) and cmd.delta_a_m > 0
