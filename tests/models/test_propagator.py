"""Truth propagator validation against analytic references (issue 2, section 3).

Each reference is independent of the code under test: energy from the zonal potential written
out here, Brouwer/Kozai first-order J2 rates (Vallado Eqs 9-38..9-40), King-Hele's decay rate
of a circular orbit, Gauss's equation for a tangential impulse.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
import pytest

from models.constants import J2, MU_EARTH, OMEGA_EARTH, R_EARTH, SUN_MEAN_MOTION, ZONALS
from models.elements import Keplerian, cartesian_from_keplerian, nonsingular_arrays
from models.propagator import ForceModel, TruthPropagator, orbit_average
from models.reference import design_reference
from models.satellite import preset

EPOCH = datetime(2001, 1, 1, tzinfo=UTC)


def _zonal_energy(states: np.ndarray) -> np.ndarray:
    r = np.linalg.norm(states[:, :3], axis=1)
    s = states[:, 2] / r
    p = [np.ones_like(s), s]
    for n in range(2, 7):
        p.append(((2 * n - 1) * s * p[n - 1] - (n - 1) * p[n - 2]) / n)
    u = MU_EARTH / r * (1 - sum(ZONALS[n] * (R_EARTH / r) ** n * p[n] for n in range(2, 7)))
    return 0.5 * np.einsum("ij,ij->i", states[:, 3:], states[:, 3:]) - u


def test_energy_conserved_over_ten_days() -> None:
    prop = TruthPropagator(ForceModel(zonal_degree=6, drag="none", third_body=False), preset("cbers"), EPOCH,
                           rtol=1e-12, atol=1e-6)
    y0 = np.concatenate(cartesian_from_keplerian(Keplerian(7148.9e3, 1.1e-3, math.radians(98.5), 1.0, 1.5, 0.0)))
    states, _ = prop.propagate(y0, np.linspace(0, 10 * 86400, 200))
    e = _zonal_energy(states)
    assert np.max(np.abs(e / e[0] - 1)) < 1e-9


def test_j2_secular_rates() -> None:
    a, e, i = 7148.9e3, 0.01, math.radians(98.5)
    prop = TruthPropagator(ForceModel(zonal_degree=2, drag="none", third_body=False), preset("cbers"), EPOCH)
    y0 = np.concatenate(cartesian_from_keplerian(Keplerian(a, e, i, 1.0, 1.0, 0.0)))
    t = np.arange(0, 5 * 86400, 60.0)
    states, _ = prop.propagate(y0, t)
    el = nonsingular_arrays(states)
    period = 2 * math.pi * math.sqrt(a**3 / MU_EARTH)
    argp = np.unwrap(np.arctan2(orbit_average(t, el["ey"], period), orbit_average(t, el["ex"], period)))
    inner = (t > period) & (t < t[-1] - period)
    n = math.sqrt(MU_EARTH / a**3)
    p = a * (1 - e * e)
    raan_dot = -1.5 * n * J2 * (R_EARTH / p) ** 2 * math.cos(i)  # Vallado Eq 9-41 (first order)
    argp_dot = 0.75 * n * J2 * (R_EARTH / p) ** 2 * (4 - 5 * math.sin(i) ** 2)
    assert np.polyfit(t[inner], el["raan"][inner], 1)[0] == pytest.approx(raan_dot, rel=5e-3)
    assert np.polyfit(t[inner], argp[inner], 1)[0] == pytest.approx(argp_dot, rel=5e-3)


def test_exponential_decay_matches_king_hele() -> None:
    """King-Hele (Satellite Orbits in an Atmosphere, 1987): da/dt = -sqrt(mu a) B rho F for a
    circular orbit, F = (1 - omega_E r cos i / v)^2 for the rotating atmosphere. rho is averaged
    here over the orbit at the WGS-84 geodetic height, the exponential model written out."""
    from models.atmosphere import exponential_density

    a, i = 7000e3, math.radians(98.5)
    sat = preset("cbers")
    prop = TruthPropagator(ForceModel(zonal_degree=0, drag="exponential", third_body=False), sat, EPOCH)
    y0 = np.concatenate(cartesian_from_keplerian(Keplerian(a, 1e-9, i, 1.0, 0.0, 0.0)))
    t = np.arange(0, 2 * 86400, 30.0)
    states, _ = prop.propagate(y0, t)
    a_osc = nonsingular_arrays(states)["a"]
    rate = np.polyfit(t, a_osc, 1)[0]
    u = np.linspace(0, 2 * math.pi, 720, endpoint=False)
    f = 1 / 298.257223563
    h = a - R_EARTH * (1 - f * (math.sin(i) * np.sin(u)) ** 2)
    rho = float(np.mean(exponential_density(h)))
    n = math.sqrt(MU_EARTH / a**3)
    expected = -math.sqrt(MU_EARTH * a) * sat.ballistic_m2_per_kg * rho * (1 - OMEGA_EARTH * math.cos(i) / n) ** 2
    assert rate == pytest.approx(expected, rel=0.02)


def test_tangential_impulse_raises_mean_a() -> None:
    """Gauss: da = 2 a dV / V for a tangential impulse on a near-circular orbit."""
    ref = design_reference(14, 9, 26, 10.5)
    prop = TruthPropagator(ForceModel(drag="none", third_body=False), preset("cbers"), EPOCH)
    y0 = np.concatenate(cartesian_from_keplerian(Keplerian(ref.a_m, 1e-3, ref.i_rad, 1.0, math.pi / 2, 0.0)))
    period = 2 * math.pi / ref.u_dot
    st = prop.stepper(y0)
    t1 = np.arange(0, 2 * period, 20.0)
    before = nonsingular_arrays(st.states_at(t1))["a"]
    st.advance_to(2 * period)
    dv = 0.5
    dm = st.apply_impulse(np.array([0.0, dv, 0.0]))
    t2 = np.arange(2 * period, 4 * period, 20.0)
    after = nonsingular_arrays(st.states_at(t2))["a"]
    da = orbit_average(t2, after, period)[len(t2) // 2] - orbit_average(t1, before, period)[len(t1) // 2]
    assert da == pytest.approx(2 * ref.a_m * dv / ref.speed_mps, rel=0.01)
    assert dm == pytest.approx(1450 * (1 - math.exp(-dv / (9.80665 * 215))), rel=1e-12)  # Tsiolkovsky
    assert st.mass_kg == pytest.approx(1450 - dm)


def test_sun_synchronous_orbit_keeps_local_time() -> None:
    """The node of the designed reference precesses at the Sun's mean motion (full field, Sun+Moon)."""
    from models.truth import initial_state_on_reference

    ref = design_reference(14, 9, 26, 10.5)
    ini = initial_state_on_reference(ref, EPOCH)
    prop = TruthPropagator(ForceModel(drag="none", third_body=True), preset("cbers"), EPOCH)
    t = np.arange(0, 30 * 86400, 120.0)
    el = nonsingular_arrays(prop.propagate(ini.y0, t)[0])
    drift_deg = math.degrees(el["raan"][-1] - el["raan"][0] - SUN_MEAN_MOTION * t[-1])
    local_time_drift_min = drift_deg * 4.0  # 1 deg of node = 4 min of local time
    assert abs(local_time_drift_min) < 0.5


def test_mean_element_model_tracks_truth_for_30_days() -> None:
    """Mean-element vs Cowell truth (full model, NRLMSIS, moderate profile): D within 2 % of the drift
    accumulated, mean a decay within 3 %."""
    from models import spaceweather
    from models.truth import default_truth, mean_element_model, natural_run

    ref = design_reference(14, 9, 26, 10.5)
    prof = spaceweather.preset("moderate", start=EPOCH, days=32)
    prop = default_truth(preset("cbers"), EPOCH, prof, ref)
    run = natural_run(prop, ref, 30)
    mp, ini = mean_element_model(prop, ref)
    x = mp.propagate(np.array(ini.mean.as_array()), run.t_s[::60])
    d_mean = ini.track.drift_m(run.t_s[::60], x[:, 4], x[:, 5])
    d_truth = run.drift_m[::60]
    assert d_truth[-1] > 10e3  # drag: ~25 km of eastward drift after 30 days with the calibrated preset
    assert abs(d_mean[-1] - d_truth[-1]) < 0.02 * abs(d_truth[-1])
    assert (x[-1, 0] - x[0, 0]) == pytest.approx(run.mean_a_m[-1] - run.mean_a_m[0], rel=0.03)


def test_geodetic_altitude_vallado_example_3_3() -> None:
    """Vallado Example 3-3 (ECEF to lat/lon/h): r = (6524.834, 6862.875, 6448.296) km -> h = 5085.22 km."""
    from models import forces as F
    from models.constants import FLATTENING

    p = np.zeros(F.N_PARAMS)
    p[F.P_RE], p[F.P_FLAT] = R_EARTH, FLATTENING
    assert F.geodetic_altitude(np.array([6524.834e3, 6862.875e3, 6448.296e3]), p) == pytest.approx(5085.22e3, abs=10)
    # over the pole the height is measured from the polar radius b = a (1 - f)
    assert F.geodetic_altitude(np.array([0.0, 0.0, 7000e3]), p) == pytest.approx(7000e3 - R_EARTH * (1 - FLATTENING))
