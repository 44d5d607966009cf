"""LTDN dead-band laws (planner/ltdn_law.py): Kuga Eqs 9-20 carried over to the local-time parabola.

Outside references: brute-force search over the inclination bias (the longest cycle that keeps the
parabola inside the band, and the worst case over the uncertainty box); the mean-element model of
models.mean_elements (J2 secular rates + the truth's Sun and Moon through the Gauss equations, the local time
free to move) propagated over the whole cycle; Vallado Eq 6-23 for the plane change.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from models import ltdn as L
from models.elements import NonSingular
from models.errors import InputError
from models.mean_elements import MeanElementPropagator, RadiusProfile
from models.propagator import ForceModel
from models.reference import design_reference
from models.satellite import preset
from models.truth import default_truth
from planner import ltdn_law as LL

DAY = 86400.0
YEAR = 365.25 * DAY
# CBERS figures (models.ltdn over 2001): di/dt = -0.0315°/yr, k = 0.11506 (°/day)/° of Ω̇ per δi
I_DOT = math.radians(-0.0315) / YEAR
K = 0.11506 / DAY * L.MINUTES_PER_RAD  # min/s of LTDN rate per rad of inclination offset


def _first_exit_s(l1: float, l2: float, start: float, band: float, t: np.ndarray) -> float:
    ell = start + l1 * t + 0.5 * l2 * t * t
    out = np.nonzero(np.abs(ell) > band * (1 + 1e-12))[0]
    return float(t[out[0]]) if out.size else float(t[-1])


@pytest.mark.parametrize(("i_dot", "band"), [(I_DOT, 10.0), (I_DOT, 3.0), (-2.0 * I_DOT, 5.0)])
def test_optimal_bias_and_interval_are_the_brute_force_optimum(i_dot, band):
    law = LL.optimal(i_dot, K, band)
    l2 = K * i_dot
    start = math.copysign(band, l2)
    t = np.linspace(0.0, 3.0 * law.interval_s, 60001)
    biases = np.linspace(0.0, 2.0 * abs(law.bias_rad), 801) * math.copysign(1.0, law.bias_rad)
    cycles = [_first_exit_s(K * b, l2, start, band, t) for b in biases]
    best = int(np.argmax(cycles))
    step = biases[1] - biases[0]
    assert abs(biases[best] - law.bias_rad) <= 1.5 * abs(step)
    assert cycles[best] == pytest.approx(law.interval_s, rel=3e-3)
    assert law.offset_min(law.peak_time_s) == pytest.approx(-start, rel=1e-12)  # the apex on the far boundary
    assert law.delta_i_per_burn_rad == pytest.approx(-i_dot * law.interval_s, rel=1e-12)  # Δi = |i̇| Δt


def test_conservative_bounds_are_the_worst_and_best_corners_of_the_uncertainty_box():
    band, xi, eps = 10.0, 0.2, math.radians(0.005)
    law = LL.conservative(I_DOT, K, band, xi, eps)
    start = math.copysign(band, K * I_DOT)
    t = np.linspace(0.0, 3.0 * law.max_interval_s, 60001)
    exits, apexes = [], []
    for f in np.linspace(1 - xi, 1 + xi, 9):
        for e in np.linspace(-eps, eps, 9):
            l1, l2 = K * (law.bias_rad + e * math.copysign(1.0, law.bias_rad)), K * I_DOT * f
            apexes.append(start + l1 * l1 / (2 * abs(l2)) * math.copysign(1.0, -l2))
            # the cycle ends when the parabola returns to the starting boundary
            tt = 2 * abs(l1 / l2)
            exits.append(tt)
            assert _first_exit_s(l1, l2, start, band, t) >= tt * (1 - 1e-3)  # never leaves through the far side
    assert max(abs(a) for a in apexes) <= band * (1 + 1e-9)
    assert min(exits) == pytest.approx(law.min_interval_s, rel=1e-9)
    assert max(exits) == pytest.approx(law.max_interval_s, rel=1e-9)
    assert not law.degenerate
    assert LL.conservative(I_DOT, K, band, 0.0, 0.0).bias_rad == pytest.approx(law.optimal.bias_rad, rel=1e-12)


def test_out_of_plane_burn_is_vallado_6_23_with_the_thrusters_arc_loss():
    sat = preset("cbers")
    a = 7148.865e3
    di = math.radians(0.06)
    burn = LL.out_of_plane_burn(di, a, 1450.0, sat, node="descending")
    v = math.sqrt(3.986004418e14 / a)
    assert burn.dv_impulsive_mps == pytest.approx(2 * v * math.sin(di / 2), rel=1e-12)
    # the arc sweeps n*tau; sinc(arc/2) of the dV turns the plane
    half = burn.arc_rad / 2
    assert burn.dv_mps * math.sin(half) / half == pytest.approx(burn.dv_impulsive_mps, rel=1e-9)
    assert burn.duration_s == pytest.approx(burn.dv_mps * 1450.0 / 20.0, rel=0.01)  # F = m dv/tau (mass ~ const)
    assert burn.dv_normal_mps < 0  # raising i at the descending node: -N
    with pytest.raises(InputError, match="delta_i_rad"):
        LL.out_of_plane_burn(1.0, a, 1450.0, sat)
    with pytest.raises(InputError, match="ltdn_band_min"):
        LL.optimal(I_DOT, K, 0.0)
    with pytest.raises(InputError, match="xi"):
        LL.conservative(I_DOT, K, 10.0, 1.0)


def test_conservative_law_keeps_the_mean_element_ltdn_in_a_ten_minute_band_for_its_interval():
    """Issue 21 target on the propagated mean-element model (the Cowell truth over the 5.4-year cycle is in
    benchmarks/ltdn.py): a CBERS orbit biased by the conservative law (ξ = 0.05) from the -10 min boundary
    stays inside ±10 min up to the law's minimum interval and returns to the boundary before its maximum."""
    ref = design_reference(14, 9, 26, 10.5)
    epoch = datetime(2001, 1, 1, tzinfo=UTC)
    prop = default_truth(preset("cbers"), epoch, None, ref, ForceModel(drag="none", third_body=True))
    band, xi = 10.0, 0.05
    jd0 = L.jd_tt(epoch)
    raan0 = float(L.mean_sun_right_ascension_rad(jd0)) + (ref.ltdn_h - band / 60.0) / L.HOURS_PER_RAD
    state = NonSingular(ref.a_m, ref.ex, ref.ey, ref.i_rad, raan0, 0.0)
    span = YEAR
    for _ in range(2):  # average the drift over the cycle itself, at the cycle's mean local time (+B/3)
        drift = L.ltdn_drift(prop, state, span_s=span, hold_ltdn_h=ref.ltdn_h + band / 180.0)
        law = LL.conservative_from_drift(drift, band, xi)
        i_ss = state.i_rad + L.sun_synchronous_inclination_offset_rad(drift)
        state = NonSingular(ref.a_m, ref.ex, ref.ey, i_ss + law.bias_rad, raan0, 0.0)
        span = law.nominal_interval_s
    assert 4 * YEAR < law.min_interval_s < law.max_interval_s < 7 * YEAR
    mp = MeanElementPropagator(prop, RadiusProfile(np.zeros(24), ref.ex, ref.ey))
    t = np.arange(0.0, law.max_interval_s + DAY, 2 * DAY)
    # the model's own rates (MeanElementPropagator.rates) with 1-day steps: the Moon's half-month terms resolved
    sol = solve_ivp(mp.rates, (0.0, t[-1]), state.as_array(), method="DOP853", t_eval=t, rtol=1e-9,
                    atol=[1e-4, 1e-12, 1e-12, 1e-12, 1e-11, 1e-10], max_step=DAY)
    assert sol.success
    x = sol.y.T
    ell = np.asarray(L.local_time_offset_min(L.ltdn_h(x[:, 4], jd0 + t / DAY), ref.ltdn_h))
    inside = t <= law.min_interval_s
    assert np.max(np.abs(ell[inside])) <= band
    assert ell[inside].max() > 0.8 * band  # it uses the band (a real excursion)
    assert np.any(ell[~inside] < -band)  # back at the starting boundary before the maximum interval


def test_a_large_plane_change_is_split_into_node_burns_of_bounded_arc():
    sat = preset("cbers")
    di = math.radians(0.176)
    whole = LL.out_of_plane_burn(di, 7148.865e3, 1450.0, sat)
    burns = LL.split_plane_change(di, 7148.865e3, 1450.0, sat, max_arc_rad=math.radians(20.0))
    assert len(burns) > 1 and whole.arc_rad > math.radians(20.0)
    assert sum(b.delta_i_rad for b in burns) == pytest.approx(di, rel=1e-12)
    assert max(b.arc_rad for b in burns) <= math.radians(20.0)
    assert [b.node for b in burns[:2]] == ["ascending", "descending"]
    total = sum(b.dv_mps for b in burns)
    assert whole.dv_impulsive_mps < total < 1.006 * whole.dv_impulsive_mps < whole.dv_mps
