"""Ground-track drift: Galski's D (Eq 1) and the drift-rate gain of a semi-major-axis offset (Galski Eq 13;
Kuga's Eqs 2-7 in the dead-band laws of planner/kuga.py).

Sign conventions: Galski's D grows eastward under drag (a below reference -> satellite ahead ->
D increases). Kuga's L is measured from the right (east) boundary towards the left one:
L = D_max - D for a right-boundary maneuver, so dL/dt = -dD/dt.
Both use the Earth rotation *relative to the orbit plane*, omega_E - Omega_dot (DESIGN.md), i.e.
Galski's T_te = 2 pi / (omega_E - Omega_dot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime, timedelta

import numpy as np

from models.constants import R_EARTH
from models.reference import ReferenceOrbit
from models.timescale import eme2000_to_earth_fixed

TWO_PI = 2 * math.pi


def wrap_pi(x: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(x) + np.pi) % TWO_PI - np.pi


@dataclass(frozen=True)
class ReferenceTrack:
    """The reference orbit's node and argument of latitude as functions of time (s since epoch)."""

    ref: ReferenceOrbit
    raan0_rad: float
    u0_rad: float

    def raan_ref(self, t_s: np.ndarray | float) -> np.ndarray | float:
        return self.raan0_rad + self.ref.raan_dot * np.asarray(t_s)

    def u_ref(self, t_s: np.ndarray | float) -> np.ndarray | float:
        return self.u0_rad + self.ref.u_dot * np.asarray(t_s)

    def drift_m(self, t_s: np.ndarray | float, raan_rad: np.ndarray | float,
                u_rad: np.ndarray | float) -> np.ndarray:
        """Galski Eq 1: D = a_e [dOmega + dalpha / (N + P/Q)]."""
        d_raan = wrap_pi(np.asarray(raan_rad) - self.raan_ref(t_s))
        d_u = wrap_pi(np.asarray(u_rad) - self.u_ref(t_s))
        return np.asarray(R_EARTH * (d_raan + d_u / self.ref.revs_per_day))


def drift_rate_change_per_delta_a(ref: ReferenceOrbit) -> float:
    """dD_dot / d(delta a) (1/s): the inverse of Galski Eq 13, -3 pi a_e / (T_te a_R)."""
    return -3 * math.pi * R_EARTH / (ref.nodal_day_s * ref.a_m)


def drift_acceleration_from_decay(decay_rate_mps: float, ref: ReferenceOrbit) -> float:
    """D_ddot (m/s^2) produced by a semi-major-axis decay rate a_dot (m/s)."""
    return drift_rate_change_per_delta_a(ref) * decay_rate_mps


def drift_from_grid_m(ref: ReferenceOrbit, epoch: datetime, raan_rad: float, u_rad: float,
                      grid_node_longitude_rad: float) -> float:
    """D (Galski Eq 1) of a state from the Earth: the Earth-fixed longitude of its next descending node against
    the nearest node of the reference grid (the N·Q + P descending-node longitudes of one repeat cycle, one of
    them ``grid_node_longitude_rad``), times the equatorial radius. East positive, as D.

    The node time and right ascension follow the mean elements (``raan_rad``, ``u_rad`` at ``epoch``, the
    reference's secular rates); the rotation to the Earth-fixed frame uses UT1 and the leap seconds of the
    packaged IERS tables (``models.timescale``). Why it equals Eq 1: a satellite Δu ahead of the reference
    crosses the node Δu/u̇ earlier, when the Earth has turned (ω_E − Ω̇)Δu/u̇ less, so its node lies
    ΔΩ + Δu/(N + P/Q) east of the reference's."""
    dt = ((math.pi - u_rad) % (2.0 * math.pi)) / ref.u_dot
    raan_n = raan_rad + ref.raan_dot * dt
    node = np.array([-math.cos(raan_n), -math.sin(raan_n), 0.0])  # the position at u = π (descending node)
    x = eme2000_to_earth_fixed(epoch + timedelta(seconds=dt)) @ node
    lam = math.atan2(float(x[1]), float(x[0]))
    spacing = 2.0 * math.pi / (ref.N * ref.Q + ref.P) if ref.Q > 0 else 2.0 * math.pi / ref.N
    dl = (lam - grid_node_longitude_rad + 0.5 * spacing) % spacing - 0.5 * spacing
    return float(R_EARTH * dl)
