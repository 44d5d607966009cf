"""Bounds on the out-of-plane part of an LTDN-band plan (planner.ltdn_bound).

Outside reference: brute force over single-maneuver plans on the same parabola (every burn day, the feasible Δi
interval from the band on a dense time grid), which no lower bound may exceed; Vallado Eq 6-23 for the ΔV of a
plane change. CBERS-like numbers: ∂Ω̇/∂i = 0.11506 (°/day)/° (models.ltdn for the 10:30 orbit), i̇ = −0.033°/year,
ℓ(0) = +3.42 min, ℓ1 = −1.49e-4 min/day (the 1 January 2001 case of benchmarks/results/ltdn.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.errors import InputError
from models.satellite import preset as satellite_preset
from planner.ltdn_bound import out_of_plane_bounds
from planner.ltdn_schedule import plan_ltdn
from planner.plan import PlanStatus

DAY = 86400.0
K = 0.11506 / DAY * 720.0 / math.pi  # min/s per rad
I_DOT = math.radians(-0.0330) / (365.25 * DAY)
BIAS0 = -1.49e-4 / DAY / K
A = 7148865.0


def _brute_single(ell0: float, bias0: float, band: float, days: float) -> float:
    """Smallest |Δi| of one plane change that keeps the parabola inside ±band over the horizon (rad)."""
    t = np.arange(0.0, days + 1e-9, 0.25)
    kd, l2 = K * DAY, K * I_DOT * DAY**2
    free = ell0 + kd * bias0 * t + 0.5 * l2 * t * t
    best = math.inf
    for tb in np.arange(0.0, days, 1.0):
        if np.any(np.abs(free[t <= tb]) > band):
            break
        m = t > tb
        lo = float(np.max((-band - free[m]) / (kd * (t[m] - tb))))
        hi = float(np.min((band - free[m]) / (kd * (t[m] - tb))))
        if lo <= hi:
            best = min(best, 0.0 if lo <= 0.0 <= hi else min(abs(lo), abs(hi)))
    return best


@pytest.mark.parametrize("days", [1200.0, 1830.0])
def test_lower_bound_is_below_every_plan_and_the_upper_plan_above_it(days):
    """The lower bound is at most the brute-force single-maneuver optimum (within 1 % of it: the bound is tight)
    and at most the schedule's Σ|Δi| (planner.ltdn_schedule, ξ = 0); the feasible grid plan is above it; the
    ΔV bound is Vallado's 2V sin(S/2)."""
    r = out_of_plane_bounds(offset0_min=3.42, bias0_rad=BIAS0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                            half_band_min=10.0, horizon_s=days * DAY, a_m=A, grid_step_s=10 * DAY)
    assert r.status == PlanStatus.OPTIMAL and r.min_maneuvers == 1 and not r.free_inside_band
    brute = _brute_single(3.42, BIAS0, 10.0, days)
    assert r.lower_delta_i_rad <= brute * (1 + 1e-9)
    assert r.lower_delta_i_rad >= 0.99 * brute
    assert r.upper_delta_i_rad >= r.lower_delta_i_rad
    sat = satellite_preset("cbers")
    sched = plan_ltdn(offset0_min=3.42, bias0_rad=BIAS0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                      d_raan_dot_d_i=0.11506 / DAY, half_band_min=10.0, horizon_s=days * DAY, a_m=A,
                      nodal_day_s=DAY, u0_rad=0.0, u_dot_rad_s=2 * math.pi / 6040.0, mass_kg=sat.mass_kg,
                      satellite=sat, xi=0.0)
    assert sum(abs(m.delta_i_rad) for m in sched.maneuvers) >= r.lower_delta_i_rad
    v = math.sqrt(3.986004418e14 / A)
    assert r.lower_dv_mps == pytest.approx(2 * v * math.sin(r.lower_delta_i_rad / 2), rel=1e-12)


def test_refined_grid_raises_the_lower_bound_and_a_short_horizon_needs_nothing():
    coarse, fine = (out_of_plane_bounds(offset0_min=3.42, bias0_rad=BIAS0, i_dot_rad_per_s=I_DOT,
                                        gain_min_per_s_per_rad=K, half_band_min=10.0, horizon_s=1800 * DAY, a_m=A,
                                        grid_step_s=s * DAY) for s in (20.0, 5.0))
    assert fine.lower_delta_i_rad >= coarse.lower_delta_i_rad * (1 - 1e-6)
    short = out_of_plane_bounds(offset0_min=3.42, bias0_rad=BIAS0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                                half_band_min=10.0, horizon_s=365 * DAY, a_m=A)
    assert short.free_inside_band and short.min_maneuvers == 0 and short.lower_dv_mps == 0.0
    with pytest.raises(InputError, match="half_band_min"):
        out_of_plane_bounds(offset0_min=0.0, bias0_rad=0.0, i_dot_rad_per_s=I_DOT, gain_min_per_s_per_rad=K,
                            half_band_min=0.0, horizon_s=DAY, a_m=A)
