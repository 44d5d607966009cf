"""Orbital elements: Cartesian <-> Keplerian, the non-singular set, osculating -> mean (J2).

Non-singular set (Kuga / Galski): a, e_x = e cos(w), e_y = e sin(w), i, RAAN, u = w + M
(``u`` is the *mean* argument of latitude, Galski's alpha).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.constants import J2, MU_EARTH, R_EARTH

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class Keplerian:
    a_m: float
    e: float
    i_rad: float
    raan_rad: float
    argp_rad: float
    nu_rad: float  # true anomaly

    @property
    def mean_anomaly_rad(self) -> float:
        return float(mean_from_true(self.nu_rad, self.e))


@dataclass(frozen=True)
class NonSingular:
    a_m: float
    ex: float
    ey: float
    i_rad: float
    raan_rad: float
    u_rad: float  # mean argument of latitude w + M

    def as_array(self) -> np.ndarray:
        return np.array([self.a_m, self.ex, self.ey, self.i_rad, self.raan_rad, self.u_rad])


def true_from_eccentric(E: float, e: float) -> float:
    return float(2.0 * np.arctan2(np.sqrt(1 + e) * np.sin(E / 2), np.sqrt(1 - e) * np.cos(E / 2)))


def eccentric_from_true(nu: float, e: float) -> float:
    return float(2.0 * np.arctan2(np.sqrt(1 - e) * np.sin(nu / 2), np.sqrt(1 + e) * np.cos(nu / 2)))


def mean_from_true(nu: float, e: float) -> float:
    E = eccentric_from_true(nu, e)
    return float(E - e * np.sin(E))


def eccentric_from_mean(M: float, e: float) -> float:
    """Kepler's equation by Newton iteration (Vallado Alg. 2), to 1e-14 rad."""
    E = M if e < 0.8 else np.pi
    for _ in range(50):
        dE = (E - e * np.sin(E) - M) / (1 - e * np.cos(E))
        E -= dE
        if abs(dE) < 1e-14:
            break
    return float(E)


def true_from_mean(M: float, e: float) -> float:
    return true_from_eccentric(eccentric_from_mean(M, e), e)


def keplerian_from_cartesian(r_m: np.ndarray, v_mps: np.ndarray, mu: float = MU_EARTH) -> Keplerian:
    """RV2COE (Vallado Alg. 9) for elliptic, non-equatorial orbits (the only kind this tool plans)."""
    r = np.asarray(r_m, dtype=float)
    v = np.asarray(v_mps, dtype=float)
    rn = np.linalg.norm(r)
    vn = np.linalg.norm(v)
    h = np.cross(r, v)
    hn = np.linalg.norm(h)
    n = np.array([-h[1], h[0], 0.0])
    e_vec = ((vn**2 - mu / rn) * r - np.dot(r, v) * v) / mu
    e = float(np.linalg.norm(e_vec))
    energy = vn**2 / 2 - mu / rn
    a = -mu / (2 * energy)
    i = float(np.arccos(np.clip(h[2] / hn, -1, 1)))
    raan = float(np.arctan2(n[1], n[0]) % TWO_PI)
    # argument of latitude (well defined for near-circular orbits)
    u_true = float(np.arctan2(np.dot(np.cross(n, r), h) / hn, np.dot(n, r)) % TWO_PI)
    if e > 1e-12:
        argp = float(np.arctan2(np.dot(np.cross(n, e_vec), h) / hn, np.dot(n, e_vec)) % TWO_PI)
    else:
        argp = 0.0
    nu = (u_true - argp) % TWO_PI
    return Keplerian(float(a), e, i, raan, argp, float(nu))


def cartesian_from_keplerian(k: Keplerian, mu: float = MU_EARTH) -> tuple[np.ndarray, np.ndarray]:
    """COE2RV (Vallado Alg. 10)."""
    p = k.a_m * (1 - k.e**2)
    r_pf = p / (1 + k.e * np.cos(k.nu_rad)) * np.array([np.cos(k.nu_rad), np.sin(k.nu_rad), 0.0])
    v_pf = np.sqrt(mu / p) * np.array([-np.sin(k.nu_rad), k.e + np.cos(k.nu_rad), 0.0])
    R = _rot_pqw_to_eci(k.raan_rad, k.i_rad, k.argp_rad)
    return R @ r_pf, R @ v_pf


def _rot_pqw_to_eci(raan: float, i: float, argp: float) -> np.ndarray:
    cO, sO = np.cos(raan), np.sin(raan)
    ci, si = np.cos(i), np.sin(i)
    cw, sw = np.cos(argp), np.sin(argp)
    return np.array(
        [
            [cO * cw - sO * sw * ci, -cO * sw - sO * cw * ci, sO * si],
            [sO * cw + cO * sw * ci, -sO * sw + cO * cw * ci, -cO * si],
            [sw * si, cw * si, ci],
        ]
    )


def nonsingular_from_keplerian(k: Keplerian) -> NonSingular:
    M = k.mean_anomaly_rad
    return NonSingular(
        k.a_m,
        k.e * np.cos(k.argp_rad),
        k.e * np.sin(k.argp_rad),
        k.i_rad,
        k.raan_rad,
        float((k.argp_rad + M) % TWO_PI),
    )


def keplerian_from_nonsingular(s: NonSingular) -> Keplerian:
    e = float(np.hypot(s.ex, s.ey))
    argp = float(np.arctan2(s.ey, s.ex) % TWO_PI) if e > 0 else 0.0
    M = (s.u_rad - argp) % TWO_PI
    return Keplerian(s.a_m, e, s.i_rad, s.raan_rad, argp, true_from_mean(M, e) % TWO_PI)


def nonsingular_from_cartesian(r_m: np.ndarray, v_mps: np.ndarray) -> NonSingular:
    return nonsingular_from_keplerian(keplerian_from_cartesian(r_m, v_mps))


def cartesian_from_nonsingular(s: NonSingular) -> tuple[np.ndarray, np.ndarray]:
    return cartesian_from_keplerian(keplerian_from_nonsingular(s))


def j2_short_period_a(a_m: float, e: float, i_rad: float, nu_rad: float, argp_rad: float) -> float:
    """First-order J2 short-period term of a: a_osc - a_mean (Kozai 1959, Astron. J. 64, Eq for a_s).

    a_sp = (J2 R^2 / a) [ (1 - 3/2 sin^2 i) ((a/r)^3 - (1-e^2)^-3/2) + 3/2 sin^2 i (a/r)^3 cos 2(w+nu) ]
    """
    a_over_r = (1 + e * np.cos(nu_rad)) / (1 - e**2)
    s2 = np.sin(i_rad) ** 2
    return float(
        J2
        * R_EARTH**2
        / a_m
        * (
            (1 - 1.5 * s2) * (a_over_r**3 - (1 - e**2) ** -1.5)
            + 1.5 * s2 * a_over_r**3 * np.cos(2 * (argp_rad + nu_rad))
        )
    )


def mean_semi_major_axis(r_m: np.ndarray, v_mps: np.ndarray) -> float:
    """Mean a from an osculating state, removing the first-order J2 short-period term."""
    k = keplerian_from_cartesian(r_m, v_mps)
    a = k.a_m
    for _ in range(3):  # the correction depends weakly on a itself
        a = k.a_m - j2_short_period_a(a, k.e, k.i_rad, k.nu_rad, k.argp_rad)
    return float(a)


def nonsingular_arrays(states: np.ndarray, mu: float = MU_EARTH) -> dict[str, np.ndarray]:
    """Vectorised osculating (a, ex, ey, i, raan, u) for an (n, 6) array of Cartesian states.

    ``u`` is the mean argument of latitude w + M (Galski's alpha), unwrapped along the series.
    """
    r = states[:, :3]
    v = states[:, 3:]
    rn = np.linalg.norm(r, axis=1)
    vn2 = np.einsum("ij,ij->i", v, v)
    h = np.cross(r, v)
    hn = np.linalg.norm(h, axis=1)
    a = 1.0 / (2.0 / rn - vn2 / mu)
    i = np.arccos(np.clip(h[:, 2] / hn, -1, 1))
    raan = np.arctan2(h[:, 0], -h[:, 1])
    rv = np.einsum("ij,ij->i", r, v)
    e_vec = ((vn2 - mu / rn)[:, None] * r - rv[:, None] * v) / mu
    # in-plane basis: P along the node line, Q = h x P / |h|
    node = np.stack([np.cos(raan), np.sin(raan), np.zeros_like(raan)], axis=1)
    qv = np.cross(h / hn[:, None], node)
    ex = np.einsum("ij,ij->i", e_vec, node)
    ey = np.einsum("ij,ij->i", e_vec, qv)
    u_true = np.arctan2(np.einsum("ij,ij->i", r, qv), np.einsum("ij,ij->i", r, node))
    e = np.hypot(ex, ey)
    argp = np.arctan2(ey, ex)
    nu = u_true - argp
    E = 2.0 * np.arctan2(np.sqrt(1 - e) * np.sin(nu / 2), np.sqrt(1 + e) * np.cos(nu / 2))
    M = E - e * np.sin(E)
    u_mean = np.unwrap(argp + M)
    return {"a": a, "ex": ex, "ey": ey, "i": i, "raan": np.unwrap(raan), "u": u_mean}
