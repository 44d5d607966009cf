"""Low-precision analytic Sun and Moon positions (Montenbruck & Gill, Satellite Orbits, sec. 3.3.2).

Accuracy ~0.1-1 % in distance and ~0.01-0.2 deg in direction: ample for third-body perturbations
and shadow of a LEO satellite. Inertial frame: mean equator and equinox of J2000 (EME2000).
``jd_tt`` is the Julian date on the TT scale.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_ARCSEC = math.pi / (180.0 * 3600.0)
_DEG = math.pi / 180.0
_EPS = 23.43929111 * _DEG  # obliquity of the ecliptic at J2000


@numba.njit(cache=True)
def sun_position_m(jd_tt: float) -> np.ndarray:
    T = (jd_tt - 2451545.0) / 36525.0
    M = (357.5256 + 35999.049 * T) * _DEG
    lam = (282.9400 * _DEG) + M + (6892.0 * math.sin(M) + 72.0 * math.sin(2 * M)) * _ARCSEC
    # No precession term: M&G's Eq 3.43 mean longitude (282.9400° + M) is referred to the equinox of J2000;
    # M&G add +1.3972° T only to go *to* the mean equinox of date. Added here it rotated the EME2000 output by
    # 50″/yr (88″ rms against JPL DE421 over 2001-2002; 20″ without it: tests/models/test_ephemeris_jpl.py).
    r = (149.619 - 2.499 * math.cos(M) - 0.021 * math.cos(2 * M)) * 1e9
    x = r * math.cos(lam)
    y = r * math.sin(lam)
    return np.array([x, y * math.cos(_EPS), y * math.sin(_EPS)])


@numba.njit(cache=True)
def moon_position_m(jd_tt: float) -> np.ndarray:
    T = (jd_tt - 2451545.0) / 36525.0
    L0 = (218.31617 + 481267.88088 * T - 1.3972 * T) * _DEG
    l = (134.96292 + 477198.86753 * T) * _DEG  # noqa: E741
    lp = (357.52543 + 35999.04944 * T) * _DEG
    F = (93.27283 + 483202.01873 * T) * _DEG
    D = (297.85027 + 445267.11135 * T) * _DEG
    dlam = (
        22640 * math.sin(l) + 769 * math.sin(2 * l) - 4586 * math.sin(l - 2 * D) + 2370 * math.sin(2 * D)
        - 668 * math.sin(lp) - 412 * math.sin(2 * F) - 212 * math.sin(2 * l - 2 * D)
        - 206 * math.sin(l + lp - 2 * D) + 192 * math.sin(l + 2 * D) - 165 * math.sin(lp - 2 * D)
        + 148 * math.sin(l - lp) - 125 * math.sin(D) - 110 * math.sin(l + lp) - 55 * math.sin(2 * F - 2 * D)
    )
    lam = L0 + dlam * _ARCSEC
    beta = (
        18520 * math.sin(F + lam - L0 + (412 * math.sin(2 * F) + 541 * math.sin(lp)) * _ARCSEC)
        - 526 * math.sin(F - 2 * D) + 44 * math.sin(l + F - 2 * D) - 31 * math.sin(-l + F - 2 * D)
        - 25 * math.sin(-2 * l + F) - 23 * math.sin(lp + F - 2 * D) + 21 * math.sin(-l + F)
        + 11 * math.sin(-lp + F - 2 * D)
    ) * _ARCSEC
    r = (
        385000 - 20905 * math.cos(l) - 3699 * math.cos(2 * D - l) - 2956 * math.cos(2 * D)
        - 570 * math.cos(2 * l) + 246 * math.cos(2 * l - 2 * D) - 205 * math.cos(lp - 2 * D)
        - 171 * math.cos(l + 2 * D) - 152 * math.cos(l + lp - 2 * D)
    ) * 1e3
    x = r * math.cos(lam) * math.cos(beta)
    y = r * math.sin(lam) * math.cos(beta)
    z = r * math.sin(beta)
    return np.array([x, y * math.cos(_EPS) - z * math.sin(_EPS), y * math.sin(_EPS) + z * math.cos(_EPS)])
