"""The compiled truth integrator (``integrator="cyrk"``: CyRK's C++ DOP853 calling the numba force
model) against scipy's DOP853 (``integrator="dop853"``) and against the analytic references of
test_propagator.py (energy of the zonal field, first-order J2 rates).

Both integrators are the same Dormand-Prince 8(5,3) method with the same error control; at rtol 1e-12 /
atol 1e-7 each one's own integration error over a few days is well under a millimetre (a 30-day
run at these tolerances differs from a 1e-13 / 1e-8 run by 0.08 m, benchmarks/results/orekit.md),
so they must agree to AGREE_POS_M in position and AGREE_POS_M x 1e-3 /s (the orbital rate) in
velocity (measured: 0.6 mm for
J2..J6 + drag + Sun/Moon, 3.5 mm with the density table, whose trilinear interpolation has kinks at
the grid lines). SRP's cylindrical shadow switches the force on and off inside a step: there each
integrator's own error against a 1e-13 / 1e-8 run is 0.6-0.8 m in 2 days, so the agreement asked is
AGREE_POS_SRP_M. The density-table branch (NRLMSIS mode) is exercised with a synthetic log-density
table, so the array addresses and shapes passed to the C callback are checked too.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
import pytest

from models import forces as F
from models.atmosphere import exponential_density
from models.constants import J2, MU_EARTH, R_EARTH
from models.elements import Keplerian, cartesian_from_keplerian, nonsingular_arrays
from models.errors import InputError
from models.propagator import Burn, DensitySource, ForceModel, TruthPropagator, orbit_average, vallado_exponential_table
from models.satellite import preset
from tests.models.test_propagator import _zonal_energy

EPOCH = datetime(2001, 1, 1, tzinfo=UTC)
TIGHT = {"rtol": 1e-12, "atol": 1e-7}
AGREE_POS_M = 0.02  # m after 2 days (~30 revolutions)
AGREE_POS_SRP_M = 5.0  # m after 2 days with the shadow discontinuity (see above)
Y0 = np.concatenate(cartesian_from_keplerian(Keplerian(7148.9e3, 1.1e-3, math.radians(98.5), 1.0, 1.5, 0.3)))


def _table_density() -> DensitySource:
    """A 4-day x 12 u x 13 altitude log-density table: the exponential model times a day-to-day and
    an along-orbit modulation (so every interpolation index matters)."""
    u = np.linspace(0.0, 2 * math.pi, 12, endpoint=False)
    alt = np.arange(500e3, 800e3 + 1.0, 25e3)
    day = np.arange(4)
    log_rho = (np.log(exponential_density(alt))[None, None, :] + 0.3 * np.cos(u)[None, :, None]
               + 0.1 * day[:, None, None])
    return DensitySource(np.ascontiguousarray(log_rho), vallado_exponential_table(), table_t0_s=0.0,
                         du=float(u[1] - u[0]), alt0_m=500e3, dalt_m=25e3)


def _pair(fm: ForceModel, density: DensitySource | None = None, **tol: float) -> tuple[TruthPropagator, ...]:
    sat = preset("cbers")
    return tuple(TruthPropagator(fm, sat, EPOCH, density=density, integrator=i, **tol) for i in ("dop853", "cyrk"))


def _assert_agree(a: np.ndarray, b: np.ndarray, pos_m: float = AGREE_POS_M) -> None:
    assert np.max(np.linalg.norm(a[:, :3] - b[:, :3], axis=1)) < pos_m
    assert np.max(np.linalg.norm(a[:, 3:] - b[:, 3:], axis=1)) < pos_m * 1e-3


@pytest.mark.parametrize("fm, density, pos_m", [
    (ForceModel(zonal_degree=2, drag="exponential", third_body=False), None, AGREE_POS_M),  # Orekit case
    (ForceModel(zonal_degree=6, drag="exponential", third_body=True), None, AGREE_POS_M),
    (ForceModel(zonal_degree=6, drag="msis", third_body=True), _table_density(), AGREE_POS_M),
    (ForceModel(zonal_degree=6, drag="exponential", third_body=True, srp=True), None, AGREE_POS_SRP_M),
], ids=["j2-expo", "j6-expo-sun-moon", "j6-table-sun-moon", "j6-expo-sun-moon-srp"])
def test_cyrk_agrees_with_scipy_dop853(fm: ForceModel, density: DensitySource | None, pos_m: float) -> None:
    scipy_prop, cyrk_prop = _pair(fm, density, **TIGHT)
    t = np.arange(0.0, 2 * 86400.0 + 1.0, 60.0)
    _assert_agree(scipy_prop.propagate(Y0, t)[0], cyrk_prop.propagate(Y0, t)[0], pos_m)


def test_cyrk_burns_at_exact_epochs_match_scipy() -> None:
    """Impulses at exact epochs (restart there), mass booked by the rocket equation in both."""
    scipy_prop, cyrk_prop = _pair(ForceModel(zonal_degree=6, drag="exponential", third_body=False), **TIGHT)
    burns = [Burn(20000.0, np.array([0.0, 0.05, 0.0])), Burn(20000.0 + 3000.5, np.array([0.01, -0.02, 0.003])),
             Burn(90000.0, np.array([0.0, 0.1, 0.0]))]
    t = np.concatenate([np.arange(0.0, 1.5 * 86400.0, 120.0), [20000.0, 23000.5, 90000.0]])
    t.sort()
    ya, ma = scipy_prop.propagate(Y0, t, burns)
    yb, mb = cyrk_prop.propagate(Y0, t, burns)
    _assert_agree(ya, yb)
    np.testing.assert_array_equal(ma, mb)
    assert mb[-1] < mb[0]


def test_cyrk_result_does_not_depend_on_how_samples_are_asked_for() -> None:
    _, cyrk_prop = _pair(ForceModel(zonal_degree=2, drag="exponential", third_body=False))
    t = np.arange(0.0, 3 * 86400.0, 60.0)
    whole = cyrk_prop.stepper(Y0).states_at(t)
    st = cyrk_prop.stepper(Y0)
    pieces = np.vstack([st.states_at(t[k:k + 7]) for k in range(0, t.size, 7)])
    np.testing.assert_array_equal(whole, pieces)
    assert st.t == t[-1]
    np.testing.assert_array_equal(st.y, whole[-1])
    assert np.array_equal(st.states_at(np.array([t[-1]]))[0], whole[-1])
    with pytest.raises(InputError, match="before the last restart"):
        st.advance_to(t[-1])
        st.states_at(np.array([t[-2]]))


def test_cyrk_energy_conserved_over_ten_days() -> None:
    """As test_propagator.test_energy_conserved_over_ten_days: 1e-9 relative (issue 2, section 3)."""
    prop = TruthPropagator(ForceModel(zonal_degree=6, drag="none", third_body=False), preset("cbers"), EPOCH,
                           rtol=1e-12, atol=1e-6, integrator="cyrk")
    states, _ = prop.propagate(Y0, np.linspace(0, 10 * 86400, 200))
    e = _zonal_energy(states)
    assert np.max(np.abs(e / e[0] - 1)) < 1e-9


def test_cyrk_j2_secular_rates() -> None:
    """Vallado Eq 9-41 first-order J2 rates of the node and perigee within 0.5 % (default tolerances)."""
    a, e, i = 7148.9e3, 0.01, math.radians(98.5)
    prop = TruthPropagator(ForceModel(zonal_degree=2, drag="none", third_body=False), preset("cbers"), EPOCH,
                           integrator="cyrk")
    y0 = np.concatenate(cartesian_from_keplerian(Keplerian(a, e, i, 1.0, 1.0, 0.0)))
    t = np.arange(0, 5 * 86400, 60.0)
    el = nonsingular_arrays(prop.propagate(y0, t)[0])
    period = 2 * math.pi * math.sqrt(a**3 / MU_EARTH)
    argp = np.unwrap(np.arctan2(orbit_average(t, el["ey"], period), orbit_average(t, el["ex"], period)))
    inner = (t > period) & (t < t[-1] - period)
    n = math.sqrt(MU_EARTH / a**3)
    p = a * (1 - e * e)
    raan_dot = -1.5 * n * J2 * (R_EARTH / p) ** 2 * math.cos(i)
    argp_dot = 0.75 * n * J2 * (R_EARTH / p) ** 2 * (4 - 5 * math.sin(i) ** 2)
    assert np.polyfit(t[inner], el["raan"][inner], 1)[0] == pytest.approx(raan_dot, rel=5e-3)
    assert np.polyfit(t[inner], argp[inner], 1)[0] == pytest.approx(argp_dot, rel=5e-3)


def test_cyrk_callback_matches_force_model() -> None:
    """The C callback's derivative equals F.rhs (same parameters and density arrays), bit for bit."""
    import ctypes

    from models.propagator import _cyrk_api, _CyrkDop853

    density = _table_density()
    prop = TruthPropagator(ForceModel(zonal_degree=6, drag="msis", third_body=True, srp=True), preset("cbers"),
                           EPOCH, density=density, integrator="cyrk")
    backend = _CyrkDop853(prop)
    backend.restart(0.0, Y0, prop.params)
    _, address = _cyrk_api()
    proto = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p)(address)
    dy = np.empty(6)
    for t in (0.0, 3600.0, 2.5 * 86400.0):
        proto(dy.ctypes.data, t, Y0.ctypes.data, backend._args.ctypes.data)
        np.testing.assert_array_equal(dy, F.rhs(t, Y0, prop.params, density.logrho, density.expo))


def test_unknown_integrator_is_an_input_error() -> None:
    with pytest.raises(InputError, match="integrator: 'rk4' is not one of dop853, cyrk"):
        TruthPropagator(ForceModel(), preset("cbers"), EPOCH, density=_table_density(), integrator="rk4")


def test_cyrk_failure_is_reported() -> None:
    prop = TruthPropagator(ForceModel(zonal_degree=2, drag="none", third_body=False), preset("cbers"), EPOCH,
                           integrator="cyrk")
    with pytest.raises(RuntimeError, match="truth integration failed"):
        prop.propagate(np.full(6, np.nan), np.array([0.0, 600.0]))
