"""Simplified GPS navigator (Galski & Orlando section 2; Galski 2001): a Kalman filter on the coarse GPS
positions, with the state extended by the systematic position error of the GPS solution.

State (9): ECI position r (3), velocity v (3), GPS position bias b (3).

* Dynamics of (r, v): zonal gravity to ``zonal_degree`` (6 by default; 2 gives the simplest
  on-board model: at the same cost it leaves a slowly varying 23 m error in the D the controller
  sees, against 2.8 m with J2..J6 -- measured over 2 days of full truth; the truth has J2..J6,
  drag, Sun and Moon), plus the Sun and Moon (``third_body``, on by default: the same analytic
  ephemerides as the truth), integrated between fixes by a numba-compiled RK4 with
  steps <= ``max_step_s``, together with the 6x6 transition matrix (variational equations; the
  gravity gradient by central differences of the compiled zonal acceleration of models/forces.py).
* Unmodelled accelerations (drag, ~3e-8 m/s^2 along-track for CBERS at 165 sfu): white acceleration
  noise of power spectral density ``accel_psd`` (m^2/s^3), discretised with the kinematic
  (constant-velocity) model.
  Measured error of the D the controller sees (estimate - truth, 10-day moderate run, seed 1, 100 m
  GPS noise with 100 m steps, one fix per 180 s): 7.9 m rms with J2..J6 only (psd 1e-8, the best
  without the Sun and Moon; lower psd is worse), 1.7 m with the Sun and Moon at psd 1e-10 (the
  default: 1e-11 lowers the scatter but the unmodelled drag biases D by 2.2 m); processing every 9 s
  fix (``SimulationConfig.nav_every_fix``) gives 0.7 m. Over a year of the critical profile (up to
  ~300 sfu) the monthly rms stays 1.4-3.1 m (one fix per 180 s).
* Bias: first-order Gauss-Markov process, time constant ``bias_tau_s`` and steady-state sigma
  ``bias_sigma_m`` per axis, so it can follow the steps of the GPS solution (for
  ``bias_tau_s`` much longer than the fix interval it is a random walk of PSD
  2 sigma^2 / tau).
* Measurement: z = r + b + white noise of ``sigma_pos_m`` per axis (positions only; the GPS velocity is
  used only to initialise the filter). Joseph-form update.
* Maneuvers: the navigator applies the *commanded* impulse at the commanded time and inflates the
  velocity covariance by the execution uncertainty (it never sees the executed one).

Output: estimate (r, v), its covariance, and the bias estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from analytics.gps import GpsSettings
from models import forces as F
from models.constants import MU_EARTH, MU_MOON, MU_SUN, R_EARTH, ZONALS
from models.ephemeris import moon_position_m, sun_position_m
from models.errors import InputError

__all__ = ["Navigator", "NavigatorSettings", "osculating_drift"]

_LIMITS = {
    "sigma_pos_m": (1e-3, 1e4, "m"),
    "bias_sigma_m": (0.0, 1e4, "m"),
    "bias_tau_s": (1.0, 1e7, "s"),
    "accel_psd": (0.0, 1e-2, "m^2/s^3"),
    "init_sigma_vel_mps": (1e-4, 1e3, "m/s"),
    "max_step_s": (0.5, 300.0, "s"),
}


@dataclass(frozen=True)
class NavigatorSettings:
    sigma_pos_m: float = 100.0  # assumed white noise of a GPS position, per axis
    bias_sigma_m: float = 100.0 / math.sqrt(3.0)  # steady-state bias sigma, per axis
    bias_tau_s: float = 480.0  # Gauss-Markov time constant (mean step duration of the GPS model)
    accel_psd: float = 1.0e-10  # m^2/s^3, unmodelled drag (module docstring: measured D error)
    init_sigma_vel_mps: float = 1.0
    zonal_degree: int = 6
    max_step_s: float = 60.0
    third_body: bool = True  # Sun and Moon in the filter dynamics (needs the epoch)

    def __post_init__(self) -> None:
        for name, (lo, hi, unit) in _LIMITS.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
                raise InputError(f"navigator.{name}: {v!r} is outside the allowed range {lo:g}..{hi:g} {unit}")
        if self.zonal_degree not in (0, 2, 3, 4, 5, 6):
            raise InputError(f"navigator.zonal_degree: {self.zonal_degree!r} is outside 0, 2..6")
        if not isinstance(self.third_body, bool):
            raise InputError(f"navigator.third_body: {self.third_body!r} is not a bool")

    @classmethod
    def matching(cls, gps: GpsSettings, **overrides: float | bool) -> NavigatorSettings:
        """Filter tuning matched to a GPS error model (white noise, step size and duration)."""
        if gps.sigma_pos_m <= 0.0:
            raise InputError(f"gps.sigma_pos_m: {gps.sigma_pos_m:g} m: the navigator needs GPS noise > 0 "
                             "(allowed range (0, 1e4] m); run with navigation off for a noise-free loop")
        kw: dict[str, float | bool] = {
            "sigma_pos_m": gps.sigma_pos_m,
            "bias_sigma_m": gps.bias_step_m / math.sqrt(3.0) if gps.has_bias else 0.0,
            "bias_tau_s": gps.mean_step_duration_s if gps.has_bias else 480.0,
            "init_sigma_vel_mps": max(gps.sigma_vel_mps, 1e-3),
        }
        kw.update(overrides)
        return cls(**kw)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, float]:
        d = {name: float(getattr(self, name)) for name in _LIMITS}
        d["zonal_degree"] = float(self.zonal_degree)
        d["third_body"] = float(self.third_body)
        return d


def gravity_params(zonal_degree: int) -> np.ndarray:
    """Parameter vector of models/forces.zonal_accel for a J2..J_n field."""
    p = np.zeros(F.N_PARAMS)
    p[F.P_MU], p[F.P_RE], p[F.P_NMAX] = MU_EARTH, R_EARTH, max(zonal_degree, 1)
    for n, jn in enumerate(ZONALS):
        p[F.P_J0 + n] = jn if n <= zonal_degree else 0.0
    return p


# ------------------------------------------------------------------------------------------------
# compiled core
# ------------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _accel_into(r0: float, r1: float, r2: float, p: np.ndarray, out: np.ndarray) -> None:
    """models.forces.zonal_accel at (r0, r1, r2) into ``out`` (its scalar core, ``zonal_accel_xyz``), without an
    array allocation per call (issue 18: 30 calls per control step)."""
    out[0], out[1], out[2] = F.zonal_accel_xyz(r0, r1, r2, p)


@numba.njit(cache=True)
def _dyn_accel_into(t: float, r0: float, r1: float, r2: float, p: np.ndarray, out: np.ndarray) -> None:
    """The filter's dynamics: zonal gravity, plus Sun and Moon when ``p[P_THIRD]`` is set (t: s since
    the epoch of ``p[P_JD0]``)."""
    _accel_into(r0, r1, r2, p, out)
    if p[F.P_THIRD] > 0.0:
        jd = p[F.P_JD0] + t / 86400.0
        r = np.empty(3)
        r[0], r[1], r[2] = r0, r1, r2
        F.add_third_body(r, sun_position_m(jd), moon_position_m(jd), p, out)


_EPH_STEPS = 3  # integration steps per quadratic of the Sun and Moon (3 x 60 s: one 180 s control step)


@numba.njit(cache=True)
def _third_body(u: float, nodes: np.ndarray, p: np.ndarray, sun: np.ndarray, moon: np.ndarray) -> None:
    """Sun and Moon positions at the fraction ``u`` of an interval of at most ``_EPH_STEPS`` integration steps
    into ``sun``, ``moon``: the quadratic through ``nodes`` (3 x 6: Sun, Moon at its start, middle and end).
    Over 180 s the Moon's jerk (~7e-9 m/s^3) leaves < 1 mm of error; exact at the three nodes."""
    if p[F.P_THIRD] > 0.0:
        l0 = 2.0 * (u - 0.5) * (u - 1.0)
        l1 = -4.0 * u * (u - 1.0)
        l2 = 2.0 * u * (u - 0.5)
        for i in range(3):
            sun[i] = l0 * nodes[0, i] + l1 * nodes[1, i] + l2 * nodes[2, i]
            moon[i] = l0 * nodes[0, 3 + i] + l1 * nodes[1, 3 + i] + l2 * nodes[2, 3 + i]


@numba.njit(cache=True)
def _stage_accel(r: np.ndarray, p: np.ndarray, sun: np.ndarray, moon: np.ndarray, out: np.ndarray) -> None:
    """:func:`_dyn_accel_into` with the Sun and Moon positions given."""
    _accel_into(r[0], r[1], r[2], p, out)
    if p[F.P_THIRD] > 0.0:
        F.add_third_body(r, sun, moon, p, out)


@numba.njit(cache=True)
def _gravity_gradient(r: np.ndarray, p: np.ndarray) -> np.ndarray:
    """d(acceleration)/d(position) by central differences of 1 m (truncation ~ h^2 |d3a/dr3|)."""
    g = np.empty((3, 3))
    _gravity_gradient_into(r, p, g, np.empty(3), np.empty(3))
    return g


@numba.njit(cache=True)
def _gravity_gradient_into(r: np.ndarray, p: np.ndarray, g: np.ndarray, ap: np.ndarray, am: np.ndarray) -> None:
    """:func:`_gravity_gradient` into ``g`` (ap, am: work arrays of 3)."""
    h = 1.0
    for j in range(3):
        d0 = h if j == 0 else 0.0
        d1 = h if j == 1 else 0.0
        d2 = h if j == 2 else 0.0
        _accel_into(r[0] + d0, r[1] + d1, r[2] + d2, p, ap)
        _accel_into(r[0] - d0, r[1] - d1, r[2] - d2, p, am)
        for i in range(3):
            g[i, j] = (ap[i] - am[i]) / (2.0 * h)


@numba.njit(cache=True)
def _rk4_stm(y0: np.ndarray, t0: float, dt: float, p: np.ndarray, max_step: float) -> tuple[np.ndarray, np.ndarray]:
    """State at ``t0 + dt`` (either sign) from ``y0`` at ``t0`` by fixed-step RK4, and the 6x6 transition matrix.

    Per step the transition is exp(A h) to 4th order with A = [[0, I], [G, 0]] frozen at the step's
    midpoint estimate (G the gravity gradient): the covariance needs Phi to ~1e-4, not the state's
    accuracy. The Sun and Moon come from three ephemeris evaluations per call (start, middle, end) through a
    quadratic (:func:`_third_body`) and the 6x6 products are written out (no BLAS calls for small matrices):
    37 -> ~15 us per 180 s step of three 60 s steps (one GPS fix per step)."""
    n = max(1, int(math.ceil(abs(dt) / max_step)))
    h = dt / n
    y = y0.copy()
    phi = np.eye(6)
    k1, k2, k3, k4 = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    a = np.empty(3)
    m = np.empty((6, 6))
    tmp = np.empty((6, 6))
    rm = np.empty(3)
    rs = np.empty(3)
    s0, m0 = np.zeros(3), np.zeros(3)  # Sun, Moon at the step start
    sh, mh = np.zeros(3), np.zeros(3)  # ... at its midpoint
    nodes = np.zeros((3, 6))
    g = np.empty((3, 3))
    ap, am = np.empty(3), np.empty(3)
    for step in range(n):
        c0 = step - step % _EPH_STEPS  # first step of this ephemeris interval
        n_c = min(_EPH_STEPS, n - c0)
        if step == c0:
            if p[F.P_THIRD] > 0.0:
                for q in range(3):
                    jd = p[F.P_JD0] + (t0 + (c0 + 0.5 * q * n_c) * h) / 86400.0
                    nodes[q, 0:3] = sun_position_m(jd)
                    nodes[q, 3:6] = moon_position_m(jd)
            _third_body(0.0, nodes, p, s0, m0)
        j_c = step - c0
        # RK4 stages of (r, v)' = (v, a(t, r))
        _stage_accel(y[0:3], p, s0, m0, a)
        for i in range(3):
            k1[i], k1[3 + i] = y[3 + i], a[i]
        _third_body((j_c + 0.5) / n_c, nodes, p, sh, mh)
        for i in range(3):
            rs[i] = y[i] + 0.5 * h * k1[i]
        _stage_accel(rs, p, sh, mh, a)
        for i in range(3):
            k2[i], k2[3 + i] = y[3 + i] + 0.5 * h * k1[3 + i], a[i]
        for i in range(3):
            rs[i] = y[i] + 0.5 * h * k2[i]
        _stage_accel(rs, p, sh, mh, a)
        for i in range(3):
            k3[i], k3[3 + i] = y[3 + i] + 0.5 * h * k2[3 + i], a[i]
        _third_body((j_c + 1.0) / n_c, nodes, p, s0, m0)  # the end of this step, the start of the next
        for i in range(3):
            rs[i] = y[i] + h * k3[i]
        _stage_accel(rs, p, s0, m0, a)
        for i in range(3):
            k4[i], k4[3 + i] = y[3 + i] + h * k3[3 + i], a[i]
        for i in range(3):
            rm[i] = y[i] + 0.5 * h * k2[i]
        for i in range(6):
            y[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        # transition of the step: I + Ah + (Ah)^2/2 + (Ah)^3/6 + (Ah)^4/24
        _gravity_gradient_into(rm, p, g, ap, am)
        h2, h3, h4 = h * h, h * h * h, h * h * h * h
        for i in range(3):
            for j in range(3):
                g2 = g[i, 0] * g[0, j] + g[i, 1] * g[1, j] + g[i, 2] * g[2, j]
                dia = (1.0 if i == j else 0.0) + g[i, j] * h2 / 2.0 + g2 * h4 / 24.0
                m[i, j] = dia
                m[3 + i, 3 + j] = dia
                m[i, 3 + j] = (h if i == j else 0.0) + g[i, j] * h3 / 6.0
                m[3 + i, j] = g[i, j] * h + g2 * h3 / 6.0
        for i in range(6):
            for j in range(6):
                acc = 0.0
                for q in range(6):
                    acc += m[i, q] * phi[q, j]
                tmp[i, j] = acc
        phi[:, :] = tmp
    return y, phi


@numba.njit(cache=True)
def _predict(x: np.ndarray, P: np.ndarray, t0: float, dt: float, p: np.ndarray, max_step: float, q_acc: float,
             tau_b: float, sig_b: float) -> None:
    """Time update in place from t0 to t0 + dt (x: 9, P: 9x9): P <- F P F^T + Q with F = diag(Phi, beta I)."""
    if dt == 0.0:
        return
    y, phi = _rk4_stm(x[0:6], t0, dt, p, max_step)
    beta = math.exp(-abs(dt) / tau_b)
    x[0:6] = y
    x[6:9] = beta * x[6:9]
    # F P F^T by blocks: rows/columns 0-5 through Phi, 6-8 scaled by beta
    fp = np.empty((9, 9))
    for i in range(9):
        for j in range(9):
            if i < 6:
                acc = 0.0
                for q in range(6):
                    acc += phi[i, q] * P[q, j]
                fp[i, j] = acc
            else:
                fp[i, j] = beta * P[i, j]
    Pn = np.empty((9, 9))
    for i in range(9):
        for j in range(9):
            if j < 6:
                acc = 0.0
                for q in range(6):
                    acc += fp[i, q] * phi[j, q]
                Pn[i, j] = acc
            else:
                Pn[i, j] = fp[i, j] * beta
    adt = abs(dt)
    qrr = q_acc * adt**3 / 3.0
    qrv = q_acc * adt**2 / 2.0
    qvv = q_acc * adt
    qb = sig_b * sig_b * (1.0 - beta * beta)
    for i in range(3):
        Pn[i, i] += qrr
        Pn[i, 3 + i] += qrv
        Pn[3 + i, i] += qrv
        Pn[3 + i, 3 + i] += qvv
        Pn[6 + i, 6 + i] += qb
    for i in range(9):
        for j in range(9):
            P[i, j] = 0.5 * (Pn[i, j] + Pn[j, i])


@numba.njit(cache=True)
def _update(x: np.ndarray, P: np.ndarray, z: np.ndarray, sig_z: float) -> None:
    """Measurement update in place: z = r + b + noise (Joseph form), H = [I 0 I] written out."""
    r2 = sig_z * sig_z
    pht = np.empty((9, 3))  # P H^T
    for i in range(9):
        for j in range(3):
            pht[i, j] = P[i, j] + P[i, 6 + j]
    S = np.empty((3, 3))  # H P H^T + R
    for i in range(3):
        for j in range(3):
            S[i, j] = pht[i, j] + pht[6 + i, j]
        S[i, i] += r2
    # S^-1 by cofactors (S symmetric positive definite, 3x3)
    c00 = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    c01 = S[1, 2] * S[2, 0] - S[1, 0] * S[2, 2]
    c02 = S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]
    det = S[0, 0] * c00 + S[0, 1] * c01 + S[0, 2] * c02
    si = np.empty((3, 3))
    si[0, 0], si[1, 0], si[2, 0] = c00 / det, c01 / det, c02 / det
    si[0, 1] = (S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]) / det
    si[1, 1] = (S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]) / det
    si[2, 1] = (S[0, 1] * S[2, 0] - S[0, 0] * S[2, 1]) / det
    si[0, 2] = (S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]) / det
    si[1, 2] = (S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]) / det
    si[2, 2] = (S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]) / det
    K = np.empty((9, 3))
    for i in range(9):
        for j in range(3):
            K[i, j] = pht[i, 0] * si[0, j] + pht[i, 1] * si[1, j] + pht[i, 2] * si[2, j]
    innov = np.empty(3)
    for i in range(3):
        innov[i] = z[i] - (x[i] + x[6 + i])
    for i in range(9):
        x[i] += K[i, 0] * innov[0] + K[i, 1] * innov[1] + K[i, 2] * innov[2]
    # (I - K H) P (I - K H)^T + R K K^T, with (I - K H) P = P - K (H P) and H P = (P H^T)^T
    a = np.empty((9, 9))
    for i in range(9):
        for j in range(9):
            a[i, j] = P[i, j] - (K[i, 0] * pht[j, 0] + K[i, 1] * pht[j, 1] + K[i, 2] * pht[j, 2])
    # a (I - K H)^T = a - (a H^T) K^T
    aht = np.empty((9, 3))
    for i in range(9):
        for j in range(3):
            aht[i, j] = a[i, j] + a[i, 6 + j]
    Pn = np.empty((9, 9))
    for i in range(9):
        for j in range(9):
            Pn[i, j] = (a[i, j] - (aht[i, 0] * K[j, 0] + aht[i, 1] * K[j, 1] + aht[i, 2] * K[j, 2])
                        + r2 * (K[i, 0] * K[j, 0] + K[i, 1] * K[j, 1] + K[i, 2] * K[j, 2]))
    for i in range(9):
        for j in range(9):
            P[i, j] = 0.5 * (Pn[i, j] + Pn[j, i])


@numba.njit(cache=True)
def _process(x: np.ndarray, P: np.ndarray, t0: float, times: np.ndarray, zs: np.ndarray, p: np.ndarray,
             max_step: float, q_acc: float, tau_b: float, sig_b: float, sig_z: float) -> float:
    t = t0
    for k in range(times.shape[0]):
        _predict(x, P, t, times[k] - t, p, max_step, q_acc, tau_b, sig_b)
        t = times[k]
        _update(x, P, zs[k], sig_z)
    return t


@numba.njit(cache=True)
def _wrap_pi(x: float) -> float:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def _elements(y: np.ndarray, mu: float) -> tuple[float, float, float, float, float, float]:
    """Osculating (a, ex, ey, i, raan, u_mean) of one state: the formulas of
    models.elements.nonsingular_arrays (raan and u wrapped to (-pi, pi])."""
    rx, ry, rz, vx, vy, vz = y[0], y[1], y[2], y[3], y[4], y[5]
    rn = math.sqrt(rx * rx + ry * ry + rz * rz)
    vn2 = vx * vx + vy * vy + vz * vz
    hx, hy, hz = ry * vz - rz * vy, rz * vx - rx * vz, rx * vy - ry * vx
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    a = 1.0 / (2.0 / rn - vn2 / mu)
    inc = math.acos(min(1.0, max(-1.0, hz / hn)))
    raan = math.atan2(hx, -hy)
    rv = rx * vx + ry * vy + rz * vz
    c1 = (vn2 - mu / rn) / mu
    c2 = rv / mu
    evx, evy, evz = c1 * rx - c2 * vx, c1 * ry - c2 * vy, c1 * rz - c2 * vz
    nx, ny = math.cos(raan), math.sin(raan)
    # q = (h / |h|) x node, node = (nx, ny, 0)
    ux, uy, uz = hx / hn, hy / hn, hz / hn
    qx, qy, qz = -uz * ny, uz * nx, ux * ny - uy * nx
    ex = evx * nx + evy * ny
    ey = evx * qx + evy * qy + evz * qz
    u_true = math.atan2(rx * qx + ry * qy + rz * qz, rx * nx + ry * ny)
    e = math.hypot(ex, ey)
    argp = math.atan2(ey, ex)
    nu = u_true - argp
    E = 2.0 * math.atan2(math.sqrt(1.0 - e) * math.sin(nu / 2.0), math.sqrt(1.0 + e) * math.cos(nu / 2.0))
    M = E - e * math.sin(E)
    return a, ex, ey, inc, raan, _wrap_pi(argp + M)


@numba.njit(cache=True)
def _drift(y: np.ndarray, t: float, c: np.ndarray) -> float:
    """Galski Eq 1 from the osculating RAAN and u; c = (mu, R_e, raan0, raan_dot, u0, u_dot, revs)."""
    _, _, _, _, raan, u = _elements(y, c[0])
    return _drift_of(raan, u, t, c)


@numba.njit(cache=True)
def _drift_of(raan: float, u: float, t: float, c: np.ndarray) -> float:
    """:func:`_drift` from the state's osculating RAAN and mean argument of latitude."""
    d_raan = _wrap_pi(raan - (c[2] + c[3] * t))
    d_u = _wrap_pi(u - (c[4] + c[5] * t))
    return float(c[1] * (d_raan + d_u / c[6]))


@numba.njit(cache=True)
def _observe(y: np.ndarray, P6: np.ndarray, t: float, c: np.ndarray) -> tuple[float, float, float, float,
                                                                              float, float]:
    """(D, sigma_D, a, ex, ey, u) of an estimate; sigma_D = sqrt(g P g^T) with g = dD/dy by central
    differences (1 m, 1 mm/s). P6 all zero gives sigma_D = 0 without the differences."""
    a, ex, ey, _, raan, u = _elements(y, c[0])
    d = _drift_of(raan, u, t, c)
    has_cov = False
    for i in range(6):
        if P6[i, i] > 0.0:
            has_cov = True
    sig = 0.0
    if has_cov:
        g = np.empty(6)
        yp = y.copy()
        for j in range(6):
            h = 1.0 if j < 3 else 1e-3
            yp[j] = y[j] + h
            dp = _drift(yp, t, c)
            yp[j] = y[j] - h
            dm = _drift(yp, t, c)
            yp[j] = y[j]
            g[j] = (dp - dm) / (2.0 * h)
        var = 0.0
        for i in range(6):
            for j in range(6):
                var += g[i] * P6[i, j] * g[j]
        sig = math.sqrt(max(var, 0.0))
    return d, sig, a, ex, ey, u


@numba.njit(cache=True)
def _process_steps(x: np.ndarray, P: np.ndarray, t0: float, times: np.ndarray, zs: np.ndarray, per_step: int,
                   p: np.ndarray, max_step: float, q_acc: float, tau_b: float, sig_b: float, sig_z: float,
                   t_steps: np.ndarray, c: np.ndarray, xs: np.ndarray, Ps: np.ndarray, obs: np.ndarray) -> float:
    """``_process`` over consecutive control steps of ``per_step`` fixes each, keeping after every step the
    filter state (xs: (m, 9), Ps: (m, 9, 9)) and the observation ``_observe`` of its estimate at ``t_steps``
    (obs: (m, 6)): the same operations in the same order as one ``_process`` and one ``_observe`` per step."""
    t = t0
    for i in range(t_steps.shape[0]):
        for k in range(i * per_step, (i + 1) * per_step):
            _predict(x, P, t, times[k] - t, p, max_step, q_acc, tau_b, sig_b)
            t = times[k]
            _update(x, P, zs[k], sig_z)
        xs[i, :] = x
        Ps[i, :, :] = P
        d, sig, a, ex, ey, u = _observe(x[0:6].copy(), P[0:6, 0:6].copy(), t_steps[i], c)
        obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3], obs[i, 4], obs[i, 5] = d, sig, a, ex, ey, u
    return t


def osculating_drift(state: np.ndarray, t_s: float, track_constants: np.ndarray,
                     cov6: np.ndarray | None = None) -> tuple[float, float, float, float, float, float]:
    """(D, sigma_D, a, ex, ey, u_mean) of one Cartesian state; see ``track_constants`` in closed_loop."""
    P6 = np.zeros((6, 6)) if cov6 is None else np.ascontiguousarray(cov6, dtype=float)
    return _observe(np.ascontiguousarray(state, dtype=float), P6, float(t_s), track_constants)


# ------------------------------------------------------------------------------------------------
# the filter object
# ------------------------------------------------------------------------------------------------


class Navigator:
    """Kalman filter on GPS positions with the GPS bias in the state (see module docstring)."""

    def __init__(self, settings: NavigatorSettings, epoch_jd_tt: float | None = None) -> None:
        """``epoch_jd_tt``: Julian date (TT) of t = 0, needed for the Sun and Moon (``settings.third_body``)."""
        self.settings = settings
        self._p = gravity_params(settings.zonal_degree)
        if settings.third_body:
            if epoch_jd_tt is None or not math.isfinite(epoch_jd_tt):
                raise InputError(f"epoch_jd_tt: {epoch_jd_tt!r}; navigator.third_body needs the epoch as a finite "
                                 "Julian date (TT)")
            self._p[F.P_THIRD], self._p[F.P_JD0] = 1.0, float(epoch_jd_tt)
            self._p[F.P_MUS], self._p[F.P_MUM] = MU_SUN, MU_MOON
        self.x = np.zeros(9)
        self.P = np.zeros((9, 9))
        self.t_s = math.nan
        self.n_updates = 0

    @property
    def initialised(self) -> bool:
        return self.n_updates > 0

    def initialise(self, t_s: float, r_gps_m: np.ndarray, v_gps_mps: np.ndarray) -> None:
        """Start from one GPS fix: r = z (uncertainty noise + bias, correlated with b), v = GPS velocity."""
        s = self.settings
        self.x = np.concatenate([np.asarray(r_gps_m, float), np.asarray(v_gps_mps, float), np.zeros(3)])
        P = np.zeros((9, 9))
        sb2, sz2 = s.bias_sigma_m**2, s.sigma_pos_m**2
        for i in range(3):
            P[i, i] = sz2 + sb2
            P[i, 6 + i] = P[6 + i, i] = -sb2
            P[6 + i, 6 + i] = max(sb2, 1e-6)
            P[3 + i, 3 + i] = s.init_sigma_vel_mps**2
        self.P = P
        self.t_s = float(t_s)
        self.n_updates = 1

    def _sig_b(self) -> float:
        return max(self.settings.bias_sigma_m, 1e-3)

    def predict_to(self, t_s: float) -> None:
        s = self.settings
        _predict(self.x, self.P, self.t_s, float(t_s) - self.t_s, self._p, s.max_step_s, s.accel_psd, s.bias_tau_s,
                 self._sig_b())
        self.t_s = float(t_s)

    def process(self, times_s: np.ndarray, r_gps_m: np.ndarray) -> None:
        """Predict to and update with each fix in turn (times increasing, after ``t_s``)."""
        s = self.settings
        self.t_s = _process(self.x, self.P, self.t_s, np.ascontiguousarray(times_s, dtype=float),
                            np.ascontiguousarray(r_gps_m, dtype=float), self._p, s.max_step_s, s.accel_psd,
                            s.bias_tau_s, self._sig_b(), s.sigma_pos_m)
        self.n_updates += len(times_s)

    def process_steps(self, times_s: np.ndarray, r_gps_m: np.ndarray, per_step: int, t_steps_s: np.ndarray,
                      track_constants: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`process` over consecutive control steps of ``per_step`` fixes each (``times_s``: all the fixes,
        ``t_steps_s``: the step times), returning after every step the state (m, 9), covariance (m, 9, 9) and the
        observation (D, sigma_D, a, ex, ey, u) of the estimate (m, 6) as ``osculating_drift`` gives it. One
        compiled call for many steps (the closed loop computes steps ahead and rolls back with :meth:`restore`
        when a command changes what follows)."""
        s = self.settings
        m = len(t_steps_s)
        if len(times_s) != m * per_step:
            raise InputError(f"times_s: {len(times_s)} fixes for {m} steps of {per_step}; the counts must match")
        xs, Ps, obs = np.empty((m, 9)), np.empty((m, 9, 9)), np.empty((m, 6))
        self.t_s = _process_steps(self.x, self.P, self.t_s, np.ascontiguousarray(times_s, dtype=float),
                                  np.ascontiguousarray(r_gps_m, dtype=float), int(per_step), self._p, s.max_step_s,
                                  s.accel_psd, s.bias_tau_s, self._sig_b(), s.sigma_pos_m,
                                  np.ascontiguousarray(t_steps_s, dtype=float),
                                  np.ascontiguousarray(track_constants, dtype=float), xs, Ps, obs)
        self.n_updates += len(times_s)
        return xs, Ps, obs

    def restore(self, t_s: float, x: np.ndarray, P: np.ndarray, n_updates: int) -> None:
        """Put the filter back to a state it had (one row of :meth:`process_steps`)."""
        self.x = np.array(x, dtype=float)
        self.P = np.array(P, dtype=float)
        self.t_s = float(t_s)
        self.n_updates = int(n_updates)

    def update(self, t_s: float, r_gps_m: np.ndarray) -> None:
        self.process(np.array([t_s]), np.asarray(r_gps_m, dtype=float).reshape(1, 3))

    def apply_impulse(self, dv_eci_mps: np.ndarray, sigma_dv_eci: np.ndarray) -> None:
        """Add the commanded impulse at the current filter time; inflate P_vv by its 3x3 covariance."""
        self.x[3:6] += np.asarray(dv_eci_mps, dtype=float)
        self.P[3:6, 3:6] += np.asarray(sigma_dv_eci, dtype=float)

    @property
    def state(self) -> np.ndarray:
        """Estimated (r, v), (6,)."""
        return self.x[:6].copy()

    @property
    def covariance(self) -> np.ndarray:
        """Covariance of (r, v), (6, 6)."""
        return self.P[:6, :6].copy()

    @property
    def bias(self) -> np.ndarray:
        return self.x[6:9].copy()
