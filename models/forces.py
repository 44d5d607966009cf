"""Force model of the truth propagator, compiled with numba (a fast core on plain floats).

Accelerations in the inertial frame (EME2000 treated as the Earth's mean equator: precession and
nutation of the pole are neglected, < 0.4 deg over 2000-2030):
  * zonal gravity J2..J6 (EGM-96) by the Legendre recursion,
  * drag with an atmosphere co-rotating with the Earth, density from a per-day NRLMSIS table
    (log-density on a grid of argument of latitude x geodetic altitude, linear in time between
    day centres) or the exponential model,
  * Sun and Moon third-body attraction (low-precision analytic ephemerides),
  * solar radiation pressure with a cylindrical shadow (optional).
The parameter vector layout is defined by ``ForceParams`` in models/propagator.py.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from models.ephemeris import moon_position_m, sun_position_m

# indices into the parameter vector
P_MU, P_RE, P_NMAX, P_J0 = 0, 1, 2, 3  # J_n at P_J0 + n, n = 0..6
P_DRAG, P_B, P_OMEGA, P_THIRD, P_JD0, P_SRP, P_CRAM, P_TAB_T0, P_DU, P_ALT0, P_DALT, P_MUS, P_MUM = (
    10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22,
)
P_PSRP, P_FLAT, P_AU = 23, 24, 25
N_PARAMS = 26

DRAG_NONE, DRAG_EXPONENTIAL, DRAG_TABLE = 0, 1, 2


@numba.njit(cache=True)
def zonal_accel_xyz(r0: float, r1: float, r2: float, p: np.ndarray) -> tuple[float, float, float]:
    """Point mass + J2..J_nmax zonal acceleration at (r0, r1, r2), as three floats (no array allocated)."""
    mu = p[P_MU]
    re = p[P_RE]
    nmax = int(p[P_NMAX])
    rn = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    s = r2 / rn
    ur0, ur1, ur2 = r0 / rn, r1 / rn, r2 / rn
    # point mass
    k = mu / (rn * rn)
    ax, ay, az = -k * ur0, -k * ur1, -k * ur2
    # Legendre P_n(s) and P_n'(s)
    pm2, pm1 = 1.0, s  # P0, P1
    dm2, dm1 = 0.0, 1.0  # P0', P1'
    q = re / rn
    qn = q
    for n in range(2, nmax + 1):
        pn = ((2 * n - 1) * s * pm1 - (n - 1) * pm2) / n
        dn = dm2 + (2 * n - 1) * pm1
        qn *= q
        jn = p[P_J0 + n]
        c = k * jn * qn
        radial = (n + 1) * pn + dn * s
        ax += c * (radial * ur0)
        ay += c * (radial * ur1)
        az += c * (radial * ur2 - dn)
        pm2, pm1 = pm1, pn
        dm2, dm1 = dm1, dn
    return ax, ay, az


@numba.njit(cache=True)
def zonal_accel(r: np.ndarray, p: np.ndarray) -> np.ndarray:
    ax, ay, az = zonal_accel_xyz(r[0], r[1], r[2], p)
    return np.array([ax, ay, az])


@numba.njit(cache=True)
def exponential_density(alt_m: float, table: np.ndarray) -> float:
    """Vallado's exponential model; ``table`` rows are (base altitude m, density kg/m^3, scale height m)."""
    n = table.shape[0]
    j = 0
    for k in range(n):
        if alt_m >= table[k, 0]:
            j = k
    return float(table[j, 1] * math.exp(-(alt_m - table[j, 0]) / table[j, 2]))


@numba.njit(cache=True)
def table_log_density(t: float, u: float, alt: float, logrho: np.ndarray, p: np.ndarray) -> float:
    """Trilinear interpolation of log density: time between day centres, periodic u, altitude."""
    nd, nu, na = logrho.shape
    td = (t + p[P_TAB_T0]) / 86400.0 - 0.5
    if td < 0.0:
        td = 0.0
    if td > nd - 1:
        td = nd - 1.0
    d0 = int(math.floor(td))
    if d0 >= nd - 1:
        d0 = nd - 2 if nd > 1 else 0
    fd = td - d0 if nd > 1 else 0.0
    d1 = d0 + 1 if nd > 1 else 0
    x = (u % (2 * math.pi)) / p[P_DU]
    u0 = int(math.floor(x)) % nu
    fu = x - math.floor(x)
    u1 = (u0 + 1) % nu
    y = (alt - p[P_ALT0]) / p[P_DALT]
    a0 = int(math.floor(y))
    if a0 < 0:
        a0 = 0
    if a0 > na - 2:
        a0 = na - 2
    fa = y - a0  # linear extrapolation in log rho beyond the grid
    res = 0.0
    for dd, wd in ((d0, 1.0 - fd), (d1, fd)):
        for uu, wu in ((u0, 1.0 - fu), (u1, fu)):
            v0 = logrho[dd, uu, a0]
            v1 = logrho[dd, uu, a0 + 1]
            res += wd * wu * (v0 + fa * (v1 - v0))
    return res


@numba.njit(cache=True)
def geodetic_altitude(r: np.ndarray, p: np.ndarray) -> float:
    """Height above the WGS-84 ellipsoid (Bowring's method, two iterations: < 1 mm in LEO)."""
    a = p[P_RE]
    f = p[P_FLAT]
    e2 = f * (2.0 - f)
    rho = math.sqrt(r[0] * r[0] + r[1] * r[1])
    z = r[2]
    lat = math.atan2(z, rho * (1.0 - e2))
    for _ in range(2):
        s = math.sin(lat)
        n = a / math.sqrt(1.0 - e2 * s * s)
        lat = math.atan2(z + e2 * n * s, rho)
    s, c = math.sin(lat), math.cos(lat)
    n = a / math.sqrt(1.0 - e2 * s * s)
    if c > 1e-3:
        return float(rho / c - n)
    return float(abs(z) / abs(s) - n * (1.0 - e2))


@numba.njit(cache=True)
def argument_of_latitude(r: np.ndarray, v: np.ndarray) -> float:
    hx = r[1] * v[2] - r[2] * v[1]
    hy = r[2] * v[0] - r[0] * v[2]
    hz = r[0] * v[1] - r[1] * v[0]
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    nxy = math.sqrt(hx * hx + hy * hy)
    cO, sO = -hy / nxy, hx / nxy
    sin_i = nxy / hn
    return math.atan2(r[2] / sin_i, r[0] * cO + r[1] * sO)


@numba.njit(cache=True)
def density(t: float, r: np.ndarray, v: np.ndarray, p: np.ndarray, logrho: np.ndarray,
            expo: np.ndarray) -> float:
    mode = int(p[P_DRAG])
    alt = geodetic_altitude(r, p)
    if mode == DRAG_EXPONENTIAL:
        return exponential_density(alt, expo)
    if mode == DRAG_TABLE:
        return math.exp(table_log_density(t, argument_of_latitude(r, v), alt, logrho, p))
    return 0.0


@numba.njit(cache=True)
def add_third_body(r: np.ndarray, rs: np.ndarray, rm: np.ndarray, p: np.ndarray, a: np.ndarray) -> None:
    """Add the Sun's (at ``rs``) and Moon's (at ``rm``) tidal accelerations at ``r`` to ``a`` in place."""
    for body, mub in ((rs, p[P_MUS]), (rm, p[P_MUM])):
        d0, d1, d2 = body[0] - r[0], body[1] - r[1], body[2] - r[2]
        dn3 = (d0 * d0 + d1 * d1 + d2 * d2) ** 1.5
        bn3 = (body[0] ** 2 + body[1] ** 2 + body[2] ** 2) ** 1.5
        a[0] += mub * (d0 / dn3 - body[0] / bn3)
        a[1] += mub * (d1 / dn3 - body[1] / bn3)
        a[2] += mub * (d2 / dn3 - body[2] / bn3)


@numba.njit(cache=True)
def acceleration(t: float, y: np.ndarray, p: np.ndarray, logrho: np.ndarray, expo: np.ndarray) -> np.ndarray:
    r = y[0:3]
    v = y[3:6]
    a = zonal_accel(r, p)
    if int(p[P_DRAG]) != DRAG_NONE:
        w = p[P_OMEGA]
        vr0 = v[0] + w * r[1]
        vr1 = v[1] - w * r[0]
        vr2 = v[2]
        vrn = math.sqrt(vr0 * vr0 + vr1 * vr1 + vr2 * vr2)
        rho = density(t, r, v, p, logrho, expo)
        c = -0.5 * rho * p[P_B] * vrn
        a[0] += c * vr0
        a[1] += c * vr1
        a[2] += c * vr2
    if p[P_THIRD] > 0.0 or p[P_SRP] > 0.0:
        jd = p[P_JD0] + t / 86400.0
        rs = sun_position_m(jd)
        if p[P_THIRD] > 0.0:
            add_third_body(r, rs, moon_position_m(jd), p, a)
        if p[P_SRP] > 0.0:
            rsn = math.sqrt(rs[0] ** 2 + rs[1] ** 2 + rs[2] ** 2)
            proj = (r[0] * rs[0] + r[1] * rs[1] + r[2] * rs[2]) / rsn
            perp2 = r[0] ** 2 + r[1] ** 2 + r[2] ** 2 - proj * proj
            lit = proj > 0.0 or perp2 > p[P_RE] ** 2  # cylindrical shadow
            if lit:
                d0, d1, d2 = r[0] - rs[0], r[1] - rs[1], r[2] - rs[2]
                dn = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                c = p[P_PSRP] * p[P_CRAM] * (p[P_AU] / dn) ** 2 / dn
                a[0] += c * d0
                a[1] += c * d1
                a[2] += c * d2
    return a


@numba.njit(cache=True)
def rhs(t: float, y: np.ndarray, p: np.ndarray, logrho: np.ndarray, expo: np.ndarray) -> np.ndarray:
    out = np.empty(6)
    a = acceleration(t, y, p, logrho, expo)
    out[0] = y[3]
    out[1] = y[4]
    out[2] = y[5]
    out[3] = a[0]
    out[4] = a[1]
    out[5] = a[2]
    return out
