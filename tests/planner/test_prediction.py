"""The planner's prediction model (planner/prediction.py).

References: the numpy and CasADi evaluations of the same closed forms against each other (1e-9); the exact
integrals against scipy's B-spline antiderivatives and adaptive quadrature; CasADi's AD against central
finite differences; Kuga Eq 7 (constant D''); Galski Eq 13 for the Ḋ jump; and the Cowell truth propagator
(models/truth.py: full force model, NRLMSIS 2.1, moderate profile) over 30 days, free and with one burn.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import BSpline

from models.drift import drift_rate_change_per_delta_a
from models.errors import InputError
from models.reference import design_reference
from planner.prediction import (
    ArcState,
    CasadiOps,
    ControlProblem,
    DdotProfile,
    DriftState,
    Margins,
    NumpyOps,
    PredictionModel,
    arc_end,
    ddot_profile_from_callable,
    excess,
    propagate_nodes,
)

EPOCH = datetime(2001, 1, 1, tzinfo=UTC)
DAY = 86400.0
REF = design_reference(14, 9, 26, 10.5)


def _profile(uniform: bool, days: float = 40.0) -> DdotProfile:
    rng = np.random.default_rng(7)
    if uniform:
        t = np.arange(0.0, days * DAY + 1.0, 3 * 3600.0)
    else:
        t = np.sort(np.concatenate(([0.0, days * DAY], rng.uniform(0.0, days * DAY, 150))))
    c = 7.4e-9 * (1.0 + 0.3 * np.sin(2 * np.pi * t / (27 * DAY)) + 0.05 * rng.standard_normal(t.size))
    return DdotProfile(t, c)


@pytest.mark.parametrize("uniform", [True, False])
def test_integrals_are_exact(uniform: bool) -> None:
    """I1, I2 equal scipy's antiderivatives of the linear B-spline and adaptive quadrature of E."""
    prof = _profile(uniform)
    t = prof.t_s
    s0 = BSpline(np.concatenate(([t[0]], t, [t[-1]])), prof.ddot_mps2, 1)
    s1, s2 = s0.antiderivative(1), s0.antiderivative(2)
    tq = np.random.default_rng(1).uniform(t[0], t[-1], 400)
    scale1 = float(np.max(np.abs(s1(t))))
    scale2 = float(np.max(np.abs(s2(t))))
    assert np.max(np.abs(prof.i1(tq) - s1(tq))) < 1e-11 * scale1
    assert np.max(np.abs(prof.i2(tq) - s2(tq))) < 1e-11 * scale2
    ops = NumpyOps(prof)
    for t0, t1 in ((1.3 * DAY, 7.9 * DAY), (20.0 * DAY, 37.5 * DAY)):
        nodes = t[(t > t0) & (t < t1)][:400]
        ref_val, _ = quad(lambda s, t1=t1: (t1 - s) * float(prof.ddot(s)), t0, t1, limit=1000, points=nodes,
                          epsabs=0.0, epsrel=1e-12)
        assert excess(ops, t0, t1) == pytest.approx(ref_val, rel=1e-9)


def test_constant_ddot_is_kuga_eq7() -> None:
    """Constant D'': D(t) = D0 + Ḋ0 t + D'' t²/2 (Kuga Eq 7 with L = -D)."""
    c = 7.4e-9
    model = PredictionModel.from_reference(REF, DdotProfile.constant(c, 100 * DAY))
    t = np.linspace(0.0, 100 * DAY, 11)
    tr = model.predict(DriftState(0.0, 50.0, -1e-3, REF.ex, REF.ey), [], t)
    assert np.allclose(tr.d_m, 50.0 - 1e-3 * t + 0.5 * c * t * t, rtol=1e-12, atol=1e-6)
    assert np.allclose(tr.d_dot_mps, -1e-3 + c * t, rtol=1e-12, atol=1e-15)


def test_burn_jump_is_galski_eq13_and_e_rotates_about_the_frozen_point() -> None:
    model = PredictionModel.from_reference(REF, DdotProfile.constant(0.0, 200 * DAY))
    g = drift_rate_change_per_delta_a(REF)
    assert g * 86400 == pytest.approx(-8.41, abs=0.01)  # DESIGN.md: 1 m of Δa drifts ≈ 8.41 m/day
    tr = model.predict(DriftState(0.0, 0.0, 0.0, 1e-4, REF.ey), [(10 * DAY, 100.0, 0.0, 0.0)],
                       np.array([10 * DAY, 20 * DAY]))
    assert tr.d_m[0] == pytest.approx(0.0, abs=1e-9)
    assert tr.d_m[1] == pytest.approx(g * 100.0 * 10 * DAY, rel=1e-12)
    # |e - e_f| is preserved by the rotation; one full period returns the vector
    period = 2 * math.pi / abs(model.argp_rate_rad_s)
    assert 115 * DAY < period < 126 * DAY  # DESIGN.md: ≈ 121 days
    tr2 = model.predict(DriftState(0.0, 0.0, 0.0, 1e-4, REF.ey), [], np.array([0.3 * period, period]))
    assert math.hypot(tr2.ex[0], tr2.ey[0] - REF.ey) == pytest.approx(1e-4, rel=1e-12)
    assert tr2.ex[1] == pytest.approx(1e-4, rel=1e-9)


@pytest.mark.parametrize("uniform", [True, False])
def test_numpy_and_casadi_agree(uniform: bool) -> None:
    """The same generic functions on numpy floats and on CasADi symbols agree to 1e-9."""
    prof = _profile(uniform)
    model = PredictionModel.from_reference(REF, prof)
    x = ca.MX.sym("x", 5)
    ep = ca.MX.sym("ep", 3)
    da = ca.MX.sym("da", 3)
    t_end = ca.MX.sym("T")
    cops = CasadiOps(prof)
    x0 = ArcState(x[0], x[1], x[2], x[3], x[4])
    nodes = propagate_nodes(cops, model, x0, [ep[k] for k in range(3)], [da[k] for k in range(3)],
                            [1e-6 * da[k] for k in range(3)], [0.0] * 3, t_end)
    out = ca.vertcat(*[ca.vertcat(n.d, n.v, n.ex, n.ey) for n in nodes])
    f = ca.Function("f", [x, ep, da, t_end], [out])
    rng = np.random.default_rng(3)
    nops = NumpyOps(prof)
    for _ in range(20):
        xv = np.array([rng.uniform(0, 2) * DAY, rng.uniform(-100, 100), rng.uniform(-2e-3, 2e-3), 1e-5, REF.ey])
        epv = np.sort(rng.uniform(3, 35, 3)) * DAY
        dav = rng.uniform(-50, 50, 3)
        tv = 39.0 * DAY
        num = propagate_nodes(nops, model, ArcState(*xv), list(epv), list(dav), list(1e-6 * dav), [0.0] * 3, tv)
        ref_vec = np.concatenate([[n.d, n.v, n.ex, n.ey] for n in num])
        sym_vec = np.asarray(f(xv, epv, dav, tv)).ravel()
        scale = np.tile([1e3, 1e-2, 1e-3, 1e-3], 4)
        assert np.max(np.abs(sym_vec - ref_vec) / scale) < 1e-9


def test_casadi_derivatives_match_finite_differences() -> None:
    """AD Jacobian and Hessian of E(t, t0) and of an arc end state vs central differences of the numpy code."""
    prof = _profile(True)
    model = PredictionModel.from_reference(REF, prof)
    cops = CasadiOps(prof)
    nops = NumpyOps(prof)
    z = ca.MX.sym("z", 4)  # t0, t1, d0, v0
    xe = arc_end(cops, model, ArcState(z[0], z[2], z[3], 1e-5, REF.ey), z[1])
    out = ca.vertcat(xe.d, xe.v, xe.ex)
    jac = ca.Function("j", [z], [ca.jacobian(out, z)])
    hes = ca.Function("h", [z], [ca.hessian(excess(cops, z[0], z[1]), z)[0]])
    z0 = np.array([4.37 * DAY, 17.91 * DAY, 20.0, -1e-3])
    steps = np.array([10.0, 10.0, 1e-3, 1e-7])

    def num(zz: np.ndarray) -> np.ndarray:
        e = arc_end(nops, model, ArcState(zz[0], zz[2], zz[3], 1e-5, REF.ey), zz[1])
        return np.array([e.d, e.v, e.ex])

    j_fd = np.column_stack([(num(z0 + steps[i] * np.eye(4)[i]) - num(z0 - steps[i] * np.eye(4)[i])) / (2 * steps[i])
                            for i in range(4)])
    j_ad = np.asarray(jac(z0))
    assert np.allclose(j_ad, j_fd, rtol=1e-6, atol=1e-12)

    def grad_e(zz: np.ndarray) -> np.ndarray:  # analytic: dE/dt0 = -D''(t0)(t1 - t0), dE/dt1 = I1(t1) - I1(t0)
        return np.array([-float(prof.ddot(zz[0])) * (zz[1] - zz[0]), float(nops.i1(zz[1])) - float(nops.i1(zz[0]))])

    h_fd = np.column_stack([(grad_e(z0 + steps[i] * np.eye(4)[i]) - grad_e(z0 - steps[i] * np.eye(4)[i]))
                            / (2 * steps[i]) for i in range(2)])
    h_ad = np.asarray(hes(z0))[:2, :2]
    assert np.allclose(h_ad, h_fd, rtol=1e-5, atol=1e-18)


def test_callable_sampling_and_input_errors() -> None:
    t = np.linspace(0.0, 10 * DAY, 11)
    p1 = ddot_profile_from_callable(lambda tt: 7e-9 + 0 * np.asarray(tt), t)

    class Scalar:
        def ddot_mps2(self, t_s: float) -> float:
            if not isinstance(t_s, float):
                raise TypeError("scalar only")
            return 7e-9

    p2 = ddot_profile_from_callable(Scalar(), t)
    assert np.allclose(p1.ddot_mps2, p2.ddot_mps2)
    with pytest.raises(InputError, match="strictly increasing"):
        DdotProfile(np.array([0.0, 2.0, 1.0]), np.zeros(3))
    with pytest.raises(InputError, match=r"ddot_mps2\[1\] = nan"):
        DdotProfile(np.array([0.0, 1.0, 2.0]), np.array([0.0, np.nan, 0.0]))
    with pytest.raises(InputError, match="allowed range"):
        DdotProfile(np.array([0.0, 1.0]), np.array([0.0, 1.0]))
    with pytest.raises(InputError, match="lengths must match"):
        DdotProfile(np.array([0.0, 1.0]), np.array([0.0, 1.0, 2.0]))
    with pytest.raises(InputError, match="d_dot_mps"):
        DriftState(0.0, 0.0, float("nan"), 0.0, 0.0)
    model = PredictionModel.from_reference(REF, p1)
    with pytest.raises(InputError, match="outside the allowed range"):
        model.predict(DriftState(0.0, 0.0, 0.0, 0.0, REF.ey), [], np.array([11 * DAY]))
    x0 = DriftState(0.0, 0.0, 0.0, 0.0, REF.ey)
    with pytest.raises(InputError, match="deadband"):
        ControlProblem(model, x0, 100.0, -100.0, 5 * DAY)
    with pytest.raises(InputError, match="horizon"):
        ControlProblem(model, x0, -100.0, 100.0, 20 * DAY)
    with pytest.raises(InputError, match="margins.xi"):
        Margins(xi=1.5)


# --------------------------------------------------------------------------------------------------
# against the truth propagator
# --------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def truth_setup():  # type: ignore[no-untyped-def]
    from models import spaceweather
    from models.satellite import preset
    from models.truth import default_truth, mean_element_model, natural_run

    prof = spaceweather.preset("moderate", start=EPOCH, days=32)
    prop = default_truth(preset("cbers"), EPOCH, prof, REF)
    mp, ini = mean_element_model(prop, REF)
    run = natural_run(prop, REF, 30, sample_s=60.0)
    return prop, mp, ini, run


def _pred_model(mp, ini, hold: bool) -> tuple[PredictionModel, DriftState]:  # type: ignore[no-untyped-def]
    from planner.prediction import ddot_profile_from_mean_model, drift_rate_from_mean_model

    tg = np.arange(0.0, 30 * DAY + 1.0, 3 * 3600.0)
    prof = ddot_profile_from_mean_model(mp, ini, tg, hold_reference_a=hold)
    v0 = drift_rate_from_mean_model(mp, ini)
    return PredictionModel.from_reference(REF, prof), DriftState(0.0, 0.0, v0, ini.mean.ex, ini.mean.ey)


def test_free_drift_matches_truth_over_30_days(truth_setup) -> None:  # type: ignore[no-untyped-def]
    """Prediction from the mean-model D'' (natural decay) vs the truth's orbit-averaged D: within 3 %."""
    _, mp, ini, run = truth_setup
    model, x0 = _pred_model(mp, ini, hold=False)
    days = np.arange(5, 31)
    idx = (days * DAY / 60.0).astype(int)
    d_truth = run.drift_m[idx]
    d_pred = model.predict(x0, [], run.t_s[idx]).d_m
    assert d_truth[-1] > 10e3  # ~25 km of eastward drift after 30 days (calibrated CBERS preset)
    assert np.all(np.abs(d_pred - d_truth) <= 0.03 * np.abs(d_truth) + 50.0)
    assert abs(d_pred[-1] - d_truth[-1]) <= 0.02 * abs(d_truth[-1])
    # holding the reference a changes D'' by the density of ~180 m of decay: < 1 %
    model_h, _ = _pred_model(mp, ini, hold=True)
    assert abs(model_h.predict(x0, [], [30 * DAY]).d_m[0] - d_pred[-1]) < 0.01 * abs(d_pred[-1])


def test_one_burn_matches_truth(truth_setup) -> None:  # type: ignore[no-untyped-def]
    """A +200 m Δa burn at day 10 (one tangential impulse ΔV = V Δa / 2a): predicted D and the burn's
    effect on D within 3 % of the truth."""
    from models.elements import nonsingular_arrays
    from models.propagator import orbit_average

    prop, mp, ini, run = truth_setup
    model, x0 = _pred_model(mp, ini, hold=False)
    t_b, da = 10 * DAY, 200.0
    dv = REF.speed_mps * da / (2.0 * REF.a_m)
    st = prop.stepper(ini.y0)
    st.advance_to(t_b)
    st.apply_impulse(np.array([0.0, dv, 0.0]))
    t_post = np.arange(t_b, 30 * DAY + 1.0, 60.0)
    el = nonsingular_arrays(st.states_at(t_post))
    period = 2 * math.pi / REF.u_dot
    d_truth = ini.track.drift_m(t_post, orbit_average(t_post, el["raan"], period),
                                orbit_average(t_post, el["u"], period))
    days = np.arange(12, 31)
    k = ((days * DAY - t_b) / 60.0).astype(int)
    d_pred = model.predict(x0, [(t_b, da, 0.0, 0.0)], t_post[k]).d_m
    nat_truth = run.drift_m[(days * DAY / 60.0).astype(int)]
    effect_truth = d_truth[k] - nat_truth
    effect_pred = drift_rate_change_per_delta_a(REF) * da * (t_post[k] - t_b)
    assert effect_pred[-1] < -30e3  # -8.41 m/day per m x 200 m x 20 days
    assert np.all(np.abs(effect_truth - effect_pred) <= 0.03 * np.abs(effect_pred) + 50.0)
    swing = np.abs(nat_truth) + np.abs(effect_pred)
    assert np.all(np.abs(d_pred - d_truth[k]) <= 0.03 * swing)
