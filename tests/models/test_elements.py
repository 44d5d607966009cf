"""Element conversions against outside references: Vallado Example 2-5 and sgp4's tcppver.out."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import sgp4

from models.elements import (
    Keplerian,
    cartesian_from_keplerian,
    cartesian_from_nonsingular,
    keplerian_from_cartesian,
    mean_semi_major_axis,
    nonsingular_arrays,
    nonsingular_from_cartesian,
)

MU_WGS72 = 398600.8e9  # m^3/s^2, the gravity constant of sgp4's verification run (WGS-72)
ONE_MM = 1e-3
TEN_MICRODEG = math.radians(1e-5)


def test_vallado_example_2_5_rv2coe() -> None:
    # Vallado, Fundamentals of Astrodynamics and Applications (4th ed.), Example 2-5.
    r = np.array([6524.834, 6862.875, 6448.296]) * 1e3
    v = np.array([4.901327, 5.533756, -1.976341]) * 1e3
    k = keplerian_from_cartesian(r, v, mu=398600.4418e9)
    # inputs are rounded to 1 m and 1 mm/s; a of this e = 0.83 orbit is sensitive to them
    assert k.a_m == pytest.approx(36127.343e3, abs=10.0)
    assert k.e == pytest.approx(0.832853, abs=1e-6)
    assert math.degrees(k.i_rad) == pytest.approx(87.870, abs=1e-3)
    assert math.degrees(k.raan_rad) == pytest.approx(227.89, abs=1e-2)
    assert math.degrees(k.argp_rad) == pytest.approx(53.38, abs=1e-2)
    assert math.degrees(k.nu_rad) == pytest.approx(92.335, abs=1e-3)


def _tcppver_rows() -> list[list[float]]:
    path = Path(sgp4.__file__).with_name("tcppver.out")
    rows = []
    for line in path.read_text().splitlines():
        parts = line.split()
        if len(parts) >= 14 and not parts[0].isalpha():
            try:
                rows.append([float(x) for x in parts[:14]])
            except ValueError:
                continue
    return rows


def test_tcppver_element_lines() -> None:
    # sgp4's verification output lists r, v (km, km/s) and the osculating a, e, i, node, argp, nu, M.
    rows = [r for r in _tcppver_rows() if 0.01 < r[8] < 0.9 and 1.0 < r[9] < 179.0 and r[7] > 6500]
    assert len(rows) > 100
    for row in rows:
        k = keplerian_from_cartesian(np.array(row[1:4]) * 1e3, np.array(row[4:7]) * 1e3, mu=MU_WGS72)
        assert k.a_m == pytest.approx(row[7] * 1e3, rel=2e-9, abs=2.0)
        assert k.e == pytest.approx(row[8], abs=2e-6)
        for got, want in ((k.i_rad, row[9]), (k.raan_rad, row[10]), (k.argp_rad, row[11]), (k.nu_rad, row[12])):
            diff = (math.degrees(got) - want + 180.0) % 360.0 - 180.0
            assert abs(diff) < 2e-4, row
        m_diff = (math.degrees(k.mean_anomaly_rad) - row[13] + 180.0) % 360.0 - 180.0
        assert abs(m_diff) < 2e-4


def test_round_trip_and_vectorised_agree() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        k = Keplerian(rng.uniform(6.8e6, 8e6), rng.uniform(1e-4, 0.05), rng.uniform(0.1, 3.0),
                      rng.uniform(0, 6.28), rng.uniform(0, 6.28), rng.uniform(0, 6.28))
        r, v = cartesian_from_keplerian(k)
        s = nonsingular_from_cartesian(r, v)
        r2, v2 = cartesian_from_nonsingular(s)
        assert np.allclose(r, r2, atol=ONE_MM) and np.allclose(v, v2, atol=1e-6)
        arr = nonsingular_arrays(np.concatenate([r, v])[None, :])
        assert arr["a"][0] == pytest.approx(s.a_m, abs=ONE_MM)
        assert arr["ex"][0] == pytest.approx(s.ex, abs=1e-12)
        assert arr["ey"][0] == pytest.approx(s.ey, abs=1e-12)
        assert (arr["u"][0] - s.u_rad + math.pi) % (2 * math.pi) - math.pi == pytest.approx(0, abs=1e-9)


def test_mean_a_removes_j2_short_period() -> None:
    """The first-order J2 term (Kozai 1959) flattens the ~18 km peak-to-peak twice-per-orbit ripple of
    osculating a along a J2-only orbit to < 50 m (what is left is O(e J2) and O(J2^2))."""
    from datetime import UTC, datetime

    from models.propagator import ForceModel, TruthPropagator
    from models.satellite import preset

    prop = TruthPropagator(ForceModel(zonal_degree=2, drag="none", third_body=False), preset("cbers"),
                           datetime(2001, 1, 1, tzinfo=UTC))
    k = Keplerian(7148.9e3, 1.1e-3, math.radians(98.5), 1.0, math.pi / 2, 0.3)
    t = np.arange(0.0, 3 * 6030.0, 30.0)
    states, _ = prop.propagate(np.concatenate(cartesian_from_keplerian(k)), t)
    osc = nonsingular_arrays(states)["a"]
    mean = np.array([mean_semi_major_axis(s[:3], s[3:]) for s in states])
    assert np.ptp(osc) > 15e3
    assert np.ptp(mean) < 50.0
