"""Kuga's dead-band laws applied cycle by cycle on a mean-element prediction: the orbit mechanics of the
plan-level ``kuga`` strategy (``analytics.strategies.kuga_strategy``).

D is Galski Eq 1 on the mean RAAN and argument of latitude; the boundary crossing is interpolated between
samples; the decay rate for the coming cycle feeds ``planner.kuga.select_strategy`` (Kuga Eqs 11-20, 37-45);
the burn is one tangential burn or a two-burn pair (Kuga Eqs 46-53, ``planner.two_burn``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from models.constants import R_EARTH, SECONDS_PER_DAY
from models.drift import ReferenceTrack

SAMPLE_MIN_S = 6 * 3600.0  # s, finest sampling of the prediction (boundary crossings interpolated)
CHUNK_S = 60 * SECONDS_PER_DAY  # s, propagation chunk while looking for the next boundary crossing
DECAY_FLOOR_MPS = -1e-9  # m/s: a decay slower than 0.09 mm/day is treated as this (laws need a < 0)


def drift_rate(me: Any, track: ReferenceTrack, t: float, x: np.ndarray) -> float:
    """dD/dt [m/s] of the mean state ``x`` at ``t`` (Galski Eq 1 differentiated with the model's rates)."""
    r = me.rates(float(t), x)
    ref = track.ref
    return float(R_EARTH * ((r[4] - ref.raan_dot) + (r[5] - ref.u_dot) / ref.revs_per_day))


def boundary_crossing(me: Any, track: ReferenceTrack, bound: float, t0: float, x0: np.ndarray, d0: float, t1: float,
              d1: float) -> tuple[float, np.ndarray, float]:
    """Time, state and D where the drift crosses ``bound`` between samples (regula falsi, to 0.1 m)."""
    lo_t, lo_d, hi_t, hi_d = t0, d0, t1, d1
    t_c, x_c, d_c = t0, x0, d0
    for _ in range(6):
        frac = min(1.0, max(0.0, (bound - lo_d) / (hi_d - lo_d))) if hi_d != lo_d else 0.0
        t_c = lo_t + frac * (hi_t - lo_t)
        x_c = me.propagate(x0, np.array([t_c]), t0_s=t0)[0] if t_c > t0 + 1e-3 else x0
        d_c = float(drift_along(track, np.array([t_c]), x_c[None, :])[0])
        if abs(d_c - bound) < 0.1 or t_c <= t0 + 1e-3:
            break
        if (d_c - bound) * (lo_d - bound) > 0.0:
            lo_t, lo_d = t_c, d_c
        else:
            hi_t, hi_d = t_c, d_c
    return t_c, x_c, d_c


def cycle_decay(me: Any, track: ReferenceTrack, x: np.ndarray, t: float, t_max: float, a_ref: float,
                 deadband_m: float) -> tuple[float, float]:
    """``(ȧ_eff, ȧ_drag)`` [m/s] predicted for the coming cycle from the mean-element model.

    ȧ_drag is the mean of the model's da/dt along the profile (at a = a_ref). ȧ_eff is the decay rate
    that, in Kuga's Eq 7 ``L = K(δa t + ȧ t²/2)``, gives the ground-track acceleration the model
    predicts: ``ȧ_eff = −D̈/K`` from a quadratic fit of the free drift over the cycle, so it also carries
    the luni-solar inclination drift acting through Ω̇(i) (DESIGN.md: ~10 % of the drag term). The
    cycle length is iterated with Kuga's optimal law (Eq 12).
    """
    from planner import kuga

    k_gain = kuga.drift_gain_per_s(a_ref)
    cycle = 30.0 * SECONDS_PER_DAY
    adot_eff = adot_drag = DECAY_FLOOR_MPS
    for _ in range(2):
        t1 = max(t + SECONDS_PER_DAY, min(t + cycle, t_max))
        ts = np.linspace(t, t1, max(5, int(round((t1 - t) / SECONDS_PER_DAY)) + 1))
        xe = np.array(x, dtype=float)
        xe[0] = a_ref
        adot_drag = min(float(np.mean([me.rates(float(tt), xe)[0] for tt in ts])), DECAY_FLOOR_MPS)
        xs = me.propagate(xe, ts[1:], t0_s=t)
        d = drift_along(track, ts, np.vstack([xe[None, :], xs]))
        ddot = 2.0 * float(np.polyfit(ts - t, d, 2)[0])
        adot_eff = min(-ddot / k_gain, DECAY_FLOOR_MPS)
        cycle = min(kuga.optimal(adot_eff, deadband_m, a_ref).interval_s, 400.0 * SECONDS_PER_DAY)
    return adot_eff, adot_drag


def eccentricity_correction(dev: tuple[float, float], delta_a: float, a: float,
                             tol: float) -> tuple[str, float, float]:
    """(kind, Δe_x, Δe_y) for a maneuver of Δa when the mean e-vector is ``dev`` off the frozen point.

    A single tangential burn changes e by |Δa|/a in a direction chosen by where it burns, at no extra
    cost: aimed at the frozen point it is used when the residual stays within tol/2. Otherwise two
    burns (Kuga Eqs 46-53): the full correction is free while |Δe| <= |Δa|/a; beyond that only what
    brings |e - e_f| back to tol/2 is bought (degenerate case, Eq 53).
    """
    mag = math.hypot(*dev)
    free = abs(delta_a) / a
    ux, uy = ((-dev[0] / mag, -dev[1] / mag) if mag > 0.0 else (1.0, 0.0))
    if abs(mag - free) <= 0.5 * tol:  # a single burn aimed at the frozen point leaves |mag - free|
        return "single", free * ux, free * uy
    if mag < free:  # full correction, free of charge (|Δe| <= |Δa|/a)
        return "two-burn", -dev[0], -dev[1]
    if mag <= tol:  # still inside the tolerance: the free single burn reduces the deviation
        return "single", free * ux, free * uy
    want = mag - 0.5 * tol  # buy only what brings |e - e_f| back to tol/2
    return "two-burn", want * ux, want * uy


def drift_along(track: ReferenceTrack, t: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Galski Eq 1 on the continuous mean RAAN and u of the mean-element model, *without* wrapping: the
    track is anchored within half a turn of the initial state (``analytics.case.build_case``), so a slow node
    drift (luni-solar inclination change) that the phase compensates never shows as a 2πR/(N+P/Q) jump."""
    ref = track.ref
    d_raan = xs[:, 4] - (track.raan0_rad + ref.raan_dot * t)
    d_u = xs[:, 5] - (track.u0_rad + ref.u_dot * t)
    return np.asarray(R_EARTH * (d_raan + d_u / ref.revs_per_day), dtype=float)
