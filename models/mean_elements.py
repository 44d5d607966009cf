"""Fast mean-element propagator for planning and Monte Carlo.

State (mean): a, e_x, e_y, i, RAAN, u (mean argument of latitude). Rates:
  * J2 (+ J2^2, J4) secular rates of RAAN, w and M (models/reference.secular_rates);
  * the eccentricity vector rotates about the J2/J3 frozen point at the rate w_dot (Cook 1966):
    de_x/dt = -w_dot (e_y - e_f), de_y/dt = w_dot e_x;
  * orbit-averaged drag: da/dt = -B rho_bar sqrt(mu a) (1 - omega_E cos i / n)^2, with rho_bar the
    mean over 24 arguments of latitude of the same NRLMSIS table the truth model reads (radius from
    a RadiusProfile taken off the truth model, altitude above the ellipsoid);
  * luni-solar drift of i, RAAN and u: the Gauss equations di/dt = r cos u a_N / h,
    dRAAN/dt = r sin u a_N / (h sin i) and (near-circular) du/dt = -2 r a_R / (n a²) - cos i dRAAN/dt
    averaged numerically over 24 points of a circular orbit, with the analytic Sun and Moon positions
    of the moment. The u term (the mean radial tidal pull changes the mean motion) moves D by a few m/day
    with the half-month lunar period: without it the drag-free D-ddot of 3-day arcs was up to 2.1 m/day²
    off the truth's (4-5 m/day²), with it 0.45 m/day² (tests/planner/test_ddot.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.integrate import solve_ivp

from models import forces as F
from models.constants import R_EARTH
from models.ephemeris import moon_position_m, sun_position_m
from models.errors import Reentry
from models.propagator import TruthPropagator
from models.reference import frozen_eccentricity, secular_rates

N_AVG = 24


@dataclass(frozen=True)
class RadiusProfile:
    """Orbit radius minus mean a at N_AVG arguments of latitude, read off one orbit of the truth model.

    The J2 short-period terms give the osculating radius a constant offset of a few km and a
    cos 2u shape; with a 60-90 km density scale height, ignoring them biases drag by ~4 %.
    ``ex``, ``ey`` are the mean eccentricity components the profile was taken at; departures from
    them are added as -a (de_x cos u + de_y sin u)."""

    dr_m: np.ndarray
    ex: float
    ey: float


@numba.njit(cache=True)
def _averaged_perturbations(t: float, x: np.ndarray, p: np.ndarray, logrho: np.ndarray,
                            expo: np.ndarray, dr: np.ndarray, e0x: float, e0y: float) -> np.ndarray:
    """Returns (rho_bar, di/dt, dRAAN/dt, du/dt) from drag density and luni-solar attraction (du/dt: the
    near-circular Gauss equation du/dt = -2 r a_R / (n a²) - cos i dRAAN/dt, the luni-solar part only)."""
    a, ex, ey, inc, raan = x[0], x[1], x[2], x[3], x[4]
    mu = p[F.P_MU]
    n = math.sqrt(mu / a**3)
    h = math.sqrt(mu * a)
    ci, si = math.cos(inc), math.sin(inc)
    cO, sO = math.cos(raan), math.sin(raan)
    # orbit normal
    hx, hy, hz = si * sO, -si * cO, ci
    rho_sum = 0.0
    di = 0.0
    dO = 0.0
    dl = 0.0
    third = p[F.P_THIRD] > 0.0
    if third:
        jd = p[F.P_JD0] + t / 86400.0
        rs = sun_position_m(jd)
        rm = moon_position_m(jd)
    r = np.empty(3)
    v = np.empty(3)
    g = np.empty(3)
    for k in range(N_AVG):
        u = 2.0 * math.pi * k / N_AVG
        cu, su = math.cos(u), math.sin(u)
        rr = a + dr[k] - a * ((ex - e0x) * cu + (ey - e0y) * su)
        r[0] = rr * (cO * cu - sO * su * ci)
        r[1] = rr * (sO * cu + cO * su * ci)
        r[2] = rr * su * si
        vv = a * n
        v[0] = vv * (-cO * su - sO * cu * ci)
        v[1] = vv * (-sO * su + cO * cu * ci)
        v[2] = vv * cu * si
        if int(p[F.P_DRAG]) != F.DRAG_NONE:
            rho_sum += F.density(t, r, v, p, logrho, expo)
        if third:
            g[0] = g[1] = g[2] = 0.0
            F.add_third_body(r, rs, rm, p, g)  # the truth's own luni-solar term
            aN = g[0] * hx + g[1] * hy + g[2] * hz
            aR = (g[0] * r[0] + g[1] * r[1] + g[2] * r[2]) / rr
            di += rr * cu * aN / h
            dO += rr * su * aN / (h * si)
            dl += 2.0 * rr * aR / (n * a * a)
    out = np.empty(4)
    out[0] = rho_sum / N_AVG
    out[1] = di / N_AVG
    out[2] = dO / N_AVG
    out[3] = -dl / N_AVG - ci * out[2]
    return out


MAX_STEP_S = 86400.0  # s, the mean-element integration's largest step
REENTRY_ALTITUDE_M = 100e3  # m: a mean perigee below this altitude ends the propagation (models.errors.Reentry)


class MeanElementPropagator:
    """Shares the truth propagator's configuration (force model switches, density table, satellite)."""

    def __init__(self, truth: TruthPropagator, radius: RadiusProfile, rtol: float = 1e-10) -> None:
        self.truth = truth
        self.p = truth.params.copy()
        self.rtol = rtol
        self.radius = radius

    def rates(self, t: float, x: np.ndarray) -> np.ndarray:
        a, ex, ey, inc = x[0], x[1], x[2], x[3]
        e = math.hypot(ex, ey)
        if not a * (1.0 - e) > R_EARTH + REENTRY_ALTITUDE_M:  # (also catches a NaN)
            raise Reentry(f"the mean orbit's perigee a(1 - e) = {a * (1.0 - e):.0f} m fell below "
                          f"{REENTRY_ALTITUDE_M / 1e3:.0f} km altitude at t = {t / 86400.0:.2f} days: it re-enters")
        sec = secular_rates(a, e, inc)
        rp = self.radius
        pert = _averaged_perturbations(t, x, self.p, self.truth.density.logrho, self.truth.density.expo,
                                       rp.dr_m, rp.ex, rp.ey)
        n = math.sqrt(self.p[F.P_MU] / a**3)
        wind = (1.0 - self.p[F.P_OMEGA] * math.cos(inc) / n) ** 2
        a_dot = -self.p[F.P_B] * pert[0] * math.sqrt(self.p[F.P_MU] * a) * wind
        e_f = frozen_eccentricity(a, inc)
        return np.array([
            a_dot,
            -sec.argp_dot * (ey - e_f),
            sec.argp_dot * ex,
            pert[1],
            sec.raan_dot + pert[2],
            sec.u_dot + pert[3],
        ])

    def set_mass(self, mass_kg: float) -> None:
        sat = self.truth.satellite
        self.p[F.P_B] = sat.cd * sat.drag_area_m2 / mass_kg

    def propagate(self, x0: np.ndarray, t_eval_s: np.ndarray, t0_s: float = 0.0) -> np.ndarray:
        """Mean states (len(t_eval), 6) at the requested times (>= t0_s)."""
        t_eval = np.asarray(t_eval_s, dtype=float)
        atol = np.array([1e-4, 1e-12, 1e-12, 1e-12, 1e-11, 1e-10])
        # steps of up to a day: the averaged rates change on the scale of the daily solar inputs (a 6-h cap took 3x
        # the time for D'' 3e-8 closer to it over a year: benchmarks/results/plan_path.md)
        sol = solve_ivp(self.rates, (t0_s, float(t_eval[-1])), np.asarray(x0, dtype=float), method="DOP853",
                        t_eval=t_eval, rtol=self.rtol, atol=atol, max_step=MAX_STEP_S)
        if not sol.success:
            raise RuntimeError(f"mean-element integration failed: {sol.message}")
        return np.asarray(sol.y.T)
