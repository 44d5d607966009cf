"""Issue 18: the navigator's allocation-free compiled routines.

References: the closed-form point-mass + J2 acceleration (Vallado, Fundamentals of Astrodynamics, Eq 8-30) for the
navigator's gravity (which calls the truth's scalar core, models.forces.zonal_accel_xyz), and the navigator's own
Eq 1 observation through two element evaluations (analytics.navigator._drift)."""

from __future__ import annotations

import numpy as np

from analytics import navigator as N
from models import forces as F
from models.constants import MU_EARTH, R_EARTH


def test_zonal_acceleration_into_is_the_closed_form_j2_field() -> None:
    rng = np.random.default_rng(11)
    out = np.empty(3)
    p = N.gravity_params(2)
    j2 = float(p[F.P_J0 + 2])
    for _ in range(200):
        r = rng.normal(0.0, 1.0, 3)
        r *= rng.uniform(6.6e6, 4.2e7) / np.linalg.norm(r)
        N._accel_into(float(r[0]), float(r[1]), float(r[2]), p, out)
        rn = float(np.linalg.norm(r))
        z2 = (r[2] / rn) ** 2
        kj = -1.5 * j2 * MU_EARTH * R_EARTH**2 / rn**5
        ref = -MU_EARTH * r / rn**3 + kj * np.array([r[0] * (1 - 5 * z2), r[1] * (1 - 5 * z2), r[2] * (3 - 5 * z2)])
        assert np.allclose(out, ref, rtol=1e-12, atol=0.0)
        assert np.array_equal(out, F.zonal_accel(r, p))  # the truth's field, the same core


def test_observation_drift_equals_the_drift_of_the_state() -> None:
    rng = np.random.default_rng(12)
    c = np.array([MU_EARTH, R_EARTH, 0.3, 1.99e-7, -0.2, 1.05e-3, 14.0 + 9.0 / 26.0])
    p6 = np.diag([100.0, 100.0, 100.0, 0.01, 0.01, 0.01])
    for _ in range(100):
        r = rng.normal(0.0, 1.0, 3)
        r *= 7.1e6 / np.linalg.norm(r)
        v = np.cross([0.0, 0.0, 1.0], r) + rng.normal(0.0, 0.05, 3) * 7.4e3
        v *= 7.4e3 / np.linalg.norm(v)
        y = np.concatenate([r, v])
        t = float(rng.uniform(0.0, 3e7))
        d, sig, *_ = N._observe(y, p6, t, c)
        assert d == N._drift(y, t, c)
        assert sig > 0.0
