"""Out-of-plane maneuvers of a plan (planner/ltdn_schedule.py).

Outside references: the conservative law's own interval bounds (Kuga Eqs 13-20 carried over, docs/ltdn.md),
Galski Eq 13 (the drift-rate change per metre of a: models.drift.drift_rate_change_per_delta_a) for the
tangential part that keeps the ground track's drift rate, node passes of the mean argument of latitude.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from models import ltdn as L
from models.drift import drift_rate_change_per_delta_a
from models.errors import InputError
from models.reference import design_reference
from models.satellite import preset
from planner.ltdn_schedule import drift_rate_change_m_per_s, plan_ltdn

DAY = 86400.0
YEAR = 365.25 * DAY
REF = design_reference(14, 9, 26, 10.5)
I_DOT = math.radians(-0.0315) / YEAR  # rad/s (models.ltdn, CBERS 2001)
D_RAAN_D_I = 0.11506 / DAY  # rad/s per rad ((°/day)/°, models.ltdn for CBERS)
K = D_RAAN_D_I * L.MINUTES_PER_RAD


def _plan(offset0: float, bias0: float = 0.0, band: float = 10.0, years: float = 15.0):
    return plan_ltdn(offset0_min=offset0, bias0_rad=bias0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                     d_raan_dot_d_i=D_RAAN_D_I, half_band_min=band, horizon_s=years * YEAR, a_m=REF.a_m,
                     nodal_day_s=REF.nodal_day_s, u0_rad=0.3, u_dot_rad_s=REF.u_dot, mass_kg=1450.0,
                     satellite=preset("cbers"), xi=0.05)


@pytest.mark.parametrize(("offset0", "bias0"), [(3.4, 0.0), (-10.0, 0.0), (0.0, math.radians(0.2)), (-4.0, -1e-4)])
def test_schedule_keeps_the_band_with_maneuvers_a_law_interval_apart(offset0, bias0):
    s = _plan(offset0, bias0)
    assert s.max_excursion_min <= 10.0 + 1e-9
    assert len(s.maneuvers) >= 2
    gaps = [b.epoch_s - a.epoch_s for a, b in zip(s.maneuvers, s.maneuvers[1:], strict=False)]
    # the conservative guarantee (Kuga Eqs 13-20 carried over): from each decision, a drift anywhere in
    # [(1 − ξ) i̇, (1 + ξ) i̇] keeps the LTDN inside the band until the next one, and the fast case is at the near
    # boundary then (the open-loop plan burns no later); no cycle outlasts the law's longest
    for a, g in zip(s.maneuvers, gaps, strict=False):
        tau = [g * j / 400 for j in range(401)]
        for f in (1 - s.xi, 1.0, 1 + s.xi):
            env = [a.offset_at_burn_min + K * a.bias_after_rad * x + 0.5 * f * K * I_DOT * x * x for x in tau]
            assert max(abs(e) for e in env) <= 10.0 + 1e-6
        assert env[-1] == pytest.approx(-10.0, abs=1e-6)
    assert all(g <= s.law_max_interval_s for g in gaps)
    for m in s.maneuvers:
        assert sum(b.delta_i_rad for b in m.burns) == pytest.approx(m.delta_i_rad, rel=1e-12)
        for b in m.burns:  # every burn centred on a node of the mean argument of latitude
            u = (0.3 + REF.u_dot * b.t_s) % (2 * math.pi)
            assert min(abs(u - b.u_rad), 2 * math.pi - abs(u - b.u_rad)) < 1e-6
            assert b.t_s >= m.epoch_s
        # Galski Eq 13: the tangential part cancels the drift-rate change the plane change makes
        d_rate = drift_rate_change_m_per_s(D_RAAN_D_I, m.delta_i_rad)
        assert d_rate + drift_rate_change_per_delta_a(REF) * m.coupled_delta_a_m == pytest.approx(0.0, abs=1e-9)


def test_cbers_ten_minute_band_costs_the_drift_not_the_band():
    """Each cycle restores the inclination the Sun took: Δi per year ≈ |i̇| whatever the band (docs/ltdn.md step 4)."""
    wide, narrow = _plan(-10.0, band=10.0, years=20.0), _plan(-3.0, band=3.0, years=20.0)
    for s in (wide, narrow):  # Δi of the 3rd..last maneuvers restores the drift between the 2nd and the last
        span = (s.maneuvers[-1].epoch_s - s.maneuvers[1].epoch_s) / YEAR
        rate = sum(abs(m.delta_i_rad) for m in s.maneuvers[2:]) / span
        assert rate == pytest.approx(abs(I_DOT) * YEAR, rel=0.02)
    assert len(narrow.maneuvers) > len(wide.maneuvers)


def test_bad_inputs_are_named():
    with pytest.raises(InputError, match="ltdn_band_min"):
        _plan(0.0, band=0.0)
    with pytest.raises(InputError, match="horizon_s"):
        plan_ltdn(offset0_min=0.0, bias0_rad=0.0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                  d_raan_dot_d_i=D_RAAN_D_I, half_band_min=10.0, horizon_s=-1.0, a_m=REF.a_m,
                  nodal_day_s=REF.nodal_day_s, u0_rad=0.0, u_dot_rad_s=REF.u_dot, mass_kg=1450.0,
                  satellite=preset("cbers"))


def test_node_times_follow_the_phase_of_a_ground_track_held_orbit():
    """Holding D = R(δΩ + δu/ν) (Galski Eq 1) while the node drifts δΩ needs δu = −ν δΩ: the node burns sit on the
    nodes of u0 + u̇ t − ν (ℓ − ℓ0) π/720 (ℓ in minutes of local time, 4 min per degree of Ω); with a measured phase
    table (the in-plane plan's truth) on u0 + u̇ t + phase."""
    nu = REF.revs_per_day
    base = dict(offset0_min=3.4, bias0_rad=0.0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                d_raan_dot_d_i=D_RAAN_D_I, half_band_min=10.0, horizon_s=5 * YEAR, a_m=REF.a_m,
                nodal_day_s=REF.nodal_day_s, u0_rad=0.3, u_dot_rad_s=REF.u_dot, mass_kg=1450.0,
                satellite=preset("cbers"), xi=0.05)
    lagged = plan_ltdn(**base, revs_per_day=nu)
    m = lagged.maneuvers[0]
    lag = nu * (m.offset_at_burn_min - 3.4) * math.pi / 720.0
    assert abs(lag) > 0.5  # ≈ 48° for the first cycle's 13 min
    for b in m.burns:
        u = (0.3 + REF.u_dot * b.t_s - lag) % (2 * math.pi)
        assert min(abs(u - b.u_rad), 2 * math.pi - abs(u - b.u_rad)) < 1e-6
    t = np.linspace(0.0, 5 * YEAR, 50)
    table = plan_ltdn(**base, revs_per_day=nu, phase_t_s=t, phase_rad=np.full(t.size, 0.7))
    for b in table.maneuvers[0].burns:
        u = (0.3 + REF.u_dot * b.t_s + 0.7) % (2 * math.pi)
        assert min(abs(u - b.u_rad), 2 * math.pi - abs(u - b.u_rad)) < 1e-6
