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

import numpy as np

from models.constants import R_EARTH
from models.reference import ReferenceOrbit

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
