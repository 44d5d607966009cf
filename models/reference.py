"""Reference (phased, sun-synchronous, frozen) orbit design from (N, P, Q, local time of descending node).

Repeat condition (Kuga Eq 3 with the Earth rotation relative to the orbit plane, DESIGN.md):
the satellite completes N + P/Q revolutions of mean argument of latitude per *nodal day*
T_te = 2 pi / (omega_E - Omega_dot). With Omega_dot = the Sun's mean motion (sun-synchronism),
T_te = 86400 s to 1e-5. Secular rates are Brouwer's first-order J2 terms plus the second-order
J2^2 and first-order J4 terms (Brouwer 1959 / Vallado Eq 9-41 family), solved by Newton iteration
for the mean (Brouwer) semi-major axis and inclination.

Frozen eccentricity: the J2/J3 equilibrium of the eccentricity vector (e_x = 0,
e_y = -(J3 R / (2 J2 p)) sin i), corrected by J5 (odd-zonal series, e.g. Rosborough & Ocampo 1991).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from models.constants import J2, J3, J4, J5, MU_EARTH, OMEGA_EARTH, R_EARTH, SUN_MEAN_MOTION
from models.errors import InputError


@dataclass(frozen=True)
class SecularRates:
    raan_dot: float  # rad/s
    argp_dot: float  # rad/s
    mean_anomaly_dot: float  # rad/s (including the mean motion)

    @property
    def u_dot(self) -> float:
        return self.argp_dot + self.mean_anomaly_dot


def secular_rates(a_m: float, e: float, i_rad: float, second_order: bool = True) -> SecularRates:
    """Mean-element secular rates of RAAN, argument of perigee and mean anomaly.

    First order in J2 (Vallado Eqs 9-38..9-40); with ``second_order`` the J2^2 and J4 terms of
    Brouwer (1959) as given by Merson / Vallado Eq 9-41 (e^2 terms dropped: e ~ 1e-3).
    """
    n = math.sqrt(MU_EARTH / a_m**3)
    p = a_m * (1 - e * e)
    eta = math.sqrt(1 - e * e)
    g = (R_EARTH / p) ** 2
    c, s2 = math.cos(i_rad), math.sin(i_rad) ** 2
    raan = -1.5 * n * J2 * g * c
    argp = 0.75 * n * J2 * g * (4 - 5 * s2)
    mdot = n * (1 + 0.75 * J2 * g * eta * (2 - 3 * s2))
    if second_order:
        g2 = g * g
        raan += n * c * g2 * (
            (3.0 / 32.0) * J2**2 * (-36 - 4 * e * e + 48 * eta + (40 - 5 * e * e - 36 * eta) * s2)
            * 1.0
            + (15.0 / 32.0) * J4 * (8 + 12 * e * e - (14 + 21 * e * e) * s2)
        ) * 1.0
        argp += n * g2 * (
            (3.0 / 128.0) * J2**2 * (384 + 96 * e * e - 384 * eta
                                     + (-824 - 116 * e * e + 1056 * eta) * s2
                                     + (430 - 5 * e * e - 720 * eta) * s2 * s2)
            - (15.0 / 128.0) * J4 * (-64 - 72 * e * e + (248 + 252 * e * e) * s2
                                     - (196 + 189 * e * e) * s2 * s2)
        )
        mdot += n * g2 * eta * (
            (3.0 / 128.0) * J2**2 * (120 + 64 * eta - 40 * eta * eta
                                     + (-240 - 192 * eta + 40 * eta * eta) * s2
                                     + (105 + 144 * eta + 25 * eta * eta) * s2 * s2)
            - (45.0 / 128.0) * J4 * e * e * (-8 + 40 * s2 - 35 * s2 * s2)
        )
    return SecularRates(raan, argp, mdot)


@dataclass(frozen=True)
class ReferenceOrbit:
    N: int
    P: int
    Q: int
    ltdn_h: float  # local solar time of the descending node, hours
    a_m: float  # mean semi-major axis
    i_rad: float  # mean inclination
    ex: float
    ey: float
    raan_dot: float  # rad/s
    u_dot: float  # rad/s, mean argument of latitude rate
    nodal_day_s: float  # 2 pi / (omega_E - raan_dot) (Galski's T_te)

    @property
    def revs_per_day(self) -> float:
        return self.N + self.P / self.Q

    @property
    def eccentricity(self) -> float:
        return float(math.hypot(self.ex, self.ey))

    @property
    def ltan_h(self) -> float:
        return (self.ltdn_h + 12.0) % 24.0

    @property
    def earth_rate_rel(self) -> float:
        """Earth rotation relative to the orbit plane, rad/s (DESIGN.md: use in Kuga Eq 5)."""
        return OMEGA_EARTH - self.raan_dot

    @property
    def speed_mps(self) -> float:
        return math.sqrt(MU_EARTH / self.a_m)

    def to_dict(self) -> dict[str, Any]:
        return {
            "N": self.N, "P": self.P, "Q": self.Q,
            "ltdn": f"{int(self.ltdn_h):02d}:{round((self.ltdn_h % 1) * 60):02d}",
            "semi_major_axis_m": self.a_m,
            "inclination_deg": math.degrees(self.i_rad),
            "eccentricity_x": self.ex,
            "eccentricity_y": self.ey,
            "eccentricity": self.eccentricity,
            "argument_of_perigee_deg": math.degrees(math.atan2(self.ey, self.ex)),
            "raan_rate_deg_per_day": math.degrees(self.raan_dot) * 86400.0,
            "nodal_day_s": self.nodal_day_s,
            "revolutions_per_cycle": self.N * self.Q + self.P,
            "repeat_cycle_days": self.Q,
            # distance between adjacent tracks at the equator, perpendicular to the track (INPE: 106.25 km)
            "equator_track_spacing_m": 2 * math.pi * R_EARTH / (self.N * self.Q + self.P) * math.sin(self.i_rad),
        }


def parse_local_time(text: str) -> float:
    """'10:30' -> 10.5 hours."""
    try:
        hh, mm = text.split(":")
        h, m = int(hh), int(mm)
    except ValueError as exc:
        raise InputError(f"ltdn: '{text}' is not a local time HH:MM") from exc
    if not (0 <= h < 24 and 0 <= m < 60):
        raise InputError(f"ltdn: '{text}' is outside 00:00..23:59")
    return h + m / 60.0


def frozen_eccentricity(a_m: float, i_rad: float) -> float:
    """e_y of the frozen orbit (w = 90 deg) from the J2, J3 and J5 zonal balance.

    J3 term: -(J3 R / (2 J2 a)) sin i (Cook 1966). J5 correction (first order):
    -(J3 R/(2 J2 a)) sin i * [1 + (J5/J3)(R/a)^2 * 5/8 * (8 - 28 sin^2 i + 21 sin^4 i)/(4 - 5 sin^2 i)].
    """
    s = math.sin(i_rad)
    s2 = s * s
    k = R_EARTH / a_m
    corr = 1.0 + (J5 / J3) * k * k * (5.0 / 8.0) * (8 - 28 * s2 + 21 * s2 * s2) / (4 - 5 * s2)
    return -(J3 * k / (2 * J2)) * s * corr


def design_reference(N: int, P: int, Q: int, ltdn_h: float, second_order: bool = True) -> ReferenceOrbit:
    """Solve for the mean a and SSO inclination of a phased orbit making N + P/Q revs per nodal day."""
    if not (isinstance(N, int) and 10 <= N <= 17):
        raise InputError(f"N: {N} revolutions/day is outside 10..17 (LEO repeat orbits)")
    if not (isinstance(Q, int) and 1 <= Q <= 200):
        raise InputError(f"Q: {Q} is outside 1..200 days")
    if not (isinstance(P, int) and 0 <= P < Q):
        raise InputError(f"P: {P} must satisfy 0 <= P < Q = {Q}")
    if P and math.gcd(P, Q) != 1:
        raise InputError(f"P/Q: {P}/{Q} is not in lowest terms (gcd {math.gcd(P, Q)}); the cycle is shorter")
    if not (0.0 <= ltdn_h < 24.0):
        raise InputError(f"ltdn: {ltdn_h} h is outside 0..24 h")
    revs = N + P / Q
    nodal_day = 2 * math.pi / (OMEGA_EARTH - SUN_MEAN_MOTION)
    target_u_dot = 2 * math.pi * revs / nodal_day
    a = (MU_EARTH / target_u_dot**2) ** (1 / 3)
    i = math.radians(98.0)
    e = 1e-3
    for _ in range(50):
        x = np.array([a, i])

        def resid(x: np.ndarray, e: float = e) -> np.ndarray:
            r = secular_rates(x[0], e, x[1], second_order)
            return np.array([(r.u_dot - target_u_dot) / target_u_dot, (r.raan_dot - SUN_MEAN_MOTION) / SUN_MEAN_MOTION])

        f0 = resid(x)
        jac = np.empty((2, 2))
        for j, h in enumerate((1.0, 1e-7)):
            dx = np.zeros(2)
            dx[j] = h
            jac[:, j] = (resid(x + dx) - f0) / h
        step = np.linalg.solve(jac, -f0)
        a, i = a + step[0], i + step[1]
        e = frozen_eccentricity(a, i)
        if abs(step[0]) < 1e-6 and abs(step[1]) < 1e-13:
            break
    if not (R_EARTH + 150e3 < a < R_EARTH + 2000e3) or not math.isfinite(i):
        raise InputError(f"N, P, Q: {N}, {P}/{Q} give a = {a:.0f} m, outside LEO 150-2000 km altitude")
    rates = secular_rates(a, e, i, second_order)
    return ReferenceOrbit(N, P, Q, ltdn_h, a, i, 0.0, e, rates.raan_dot, rates.u_dot, nodal_day)


# Reference-orbit presets: name -> (N, P, Q, LTDN h). CBERS-1/2: 14 + 9/26 revolutions per nodal day,
# descending node at 10:30 (Kuga, Lopes & Rao 1996, sec. 5; Galski & Orlando, sec. 3).
REFERENCE_PRESETS: dict[str, tuple[int, int, int, float]] = {"cbers": (14, 9, 26, 10.5)}


def reference_preset(name: str) -> ReferenceOrbit:
    """The phased reference orbit of a named mission (:data:`REFERENCE_PRESETS`)."""
    if name not in REFERENCE_PRESETS:
        raise InputError(f"reference: unknown preset '{name}'; known: {', '.join(REFERENCE_PRESETS)}")
    return design_reference(*REFERENCE_PRESETS[name])
