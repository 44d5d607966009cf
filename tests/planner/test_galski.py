"""Galski & Orlando's autonomous control procedure: smoothing (Eqs 2-4), prediction and triggers
(Eqs 5-7), variable amplitude (Eqs 8-13), the tangential burn (Eq 14), and the constant-amplitude law
of their ref [1]. Closed-loop check in the truth propagator at the end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.drift import drift_rate_change_per_delta_a
from models.elements import nonsingular_arrays
from models.errors import InputError
from models.propagator import ForceModel, orbit_average
from models.reference import design_reference
from models.satellite import preset as satellite_preset
from models.spaceweather import constant
from models.truth import default_truth, initial_state_on_reference
from planner.controller import Controller, ManeuverCommand, Observation
from planner.ddot import ConstantDdot, PolynomialDdot, load_cbers_table
from planner.galski import (
    ConstantAmplitudeController,
    GalskiController,
    GalskiSettings,
    WeightedMovingAverage,
    delta_a_for_drift_rate_change_m,
    galski_delta_a_m,
    predict_drift_m,
    ripple_matched_window_s,
    tangential_dv_mps,
    target_drift_rate_mps,
    time_of_minimum_s,
    window_samples,
)

DAY = 86400.0  # s
HOUR = 3600.0  # s
DT_C = 180.0  # s, Galski sec. 3: dt_C = 3 min
one_metre = 1.0
few_metres = 3.0


@pytest.fixture(scope="module")
def ref():
    return design_reference(14, 9, 26, 10.5)


def obs(t: float, d: float, sigma: float = 0.0) -> Observation:
    return Observation(t_s=t, drift_m=d, drift_sigma_m=sigma, a_m=7.15e6, ex=0.0, ey=1e-3, u_rad=0.0)


def parabola(d0: float, v0_m_per_day: float, a_m_per_day2: float):
    v0, a = v0_m_per_day / DAY, a_m_per_day2 / DAY**2
    return (lambda t: d0 + v0 * t + 0.5 * a * t * t), (lambda t: v0 + a * t), a


# --- Eqs 2-3 -----------------------------------------------------------------------------------------


def direct_smooth(x: np.ndarray, w: np.ndarray, n: int) -> np.ndarray:
    """Eqs 2-3 evaluated literally from the stored series (no running sums)."""
    out = np.empty(x.size)
    for k in range(x.size):
        if k < n:  # Eq 2
            out[k] = (np.sum(w[:k] * x[:k]) + w[k] * x[k]) / (np.sum(w[:k]) + w[k])
        else:  # Eq 3
            f = (n - 1) / n
            out[k] = (f * np.sum(w[k - n:k] * x[k - n:k]) + w[k] * x[k]) / (f * np.sum(w[k - n:k]) + w[k])
    return out


@pytest.mark.parametrize("n", [1, 2, 7, 60])
def test_smoothing_matches_a_direct_evaluation_of_eqs_2_3(n):
    rng = np.random.default_rng(n)
    x = rng.normal(1000.0, 300.0, 400)
    sig = rng.uniform(20.0, 200.0, 400)
    w = 1.0 / sig**2
    t = DT_C * np.arange(400)
    sm = WeightedMovingAverage(n)
    got = np.array([sm.update(ti, xi, wi, si) for ti, xi, wi, si in zip(t, x, w, sig, strict=True)])
    np.testing.assert_allclose(got, direct_smooth(x, w, n), rtol=1e-12, atol=1e-9)
    # sigma of the weighted mean (coefficients c_j = f w_j for old samples, w_k for the current one)
    k = 399
    f = (n - 1) / n
    c = np.concatenate([f * w[k - n:k], [w[k]]])
    s = np.concatenate([sig[k - n:k], [sig[k]]])
    assert sm.sigma == pytest.approx(math.sqrt(np.sum(c * c * s * s)) / np.sum(c), rel=1e-9)
    assert sm.mean_time_s == pytest.approx(np.sum(c * t[k - n:k + 1]) / np.sum(c), rel=1e-12)
    # restart (S1 = S2 = S3 = S4 = 0): the output depends on the new samples only
    sm.reset()
    got2 = np.array([sm.update(ti, xi, wi) for ti, xi, wi in zip(t[:150], x[250:], w[250:], strict=False)])
    np.testing.assert_allclose(got2, direct_smooth(x[250:400], w[250:400], n), rtol=1e-12, atol=1e-9)


def test_unit_weights_eq_3_is_the_mean_of_the_window():
    sm = WeightedMovingAverage(4)
    vals = [sm.update(i * DT_C, float(v)) for i, v in enumerate([4, 8, 0, 4, 12, 4])]
    assert vals[:4] == [4.0, 6.0, 4.0, 4.0]  # Eq 2: growing mean
    assert vals[4] == pytest.approx((0.75 * (4 + 8 + 0 + 4) + 12) / (0.75 * 4 + 1))  # Eq 3
    assert vals[5] == pytest.approx((0.75 * (8 + 0 + 4 + 12) + 4) / 4.0)


def test_window_is_rounded_to_the_nearest_integer():
    assert window_samples(3 * HOUR, DT_C) == 60  # N = INT(dt_S / dt_C), sec. 3: 3 h / 3 min
    assert window_samples(40 * HOUR, DT_C) == 800
    assert window_samples(1.4 * DT_C, DT_C) == 1 and window_samples(1.6 * DT_C, DT_C) == 2


def steady_state_gain(n: int, period_s: float) -> float:
    """|H| of Eq 3's steady-state weights at frequency 2 pi / period (independent of the code)."""
    c = np.array([1.0] + [(n - 1) / n] * n)
    lag = DT_C * np.arange(n + 1)
    return float(abs(np.sum(c * np.exp(-2j * math.pi * lag / period_s))) / np.sum(c))


def test_smoothing_removes_a_short_period_ripple(ref):
    """A 450 m ripple at twice the orbital frequency (J2-like, in D from osculating elements) on a
    parabola: with a window of whole ripple periods Eqs 2-3 leave < 3 m; the paper's 3 h window leaves
    the boxcar response (~8 %) - the amount the weights predict."""
    period = 2 * math.pi / ref.u_dot
    ripple_p = period / 2
    t = np.arange(0.0, 3 * DAY, DT_C)
    d, _, _ = parabola(-800.0, 300.0, 60.0)
    clean = d(t)
    noisy = clean + 450.0 * np.sin(2 * math.pi * t / ripple_p + 0.3)
    for window, bound in ((ripple_matched_window_s(3 * HOUR, period, DT_C), few_metres), (3 * HOUR, None)):
        n = window_samples(window, DT_C)
        a, b = WeightedMovingAverage(n), WeightedMovingAverage(n)
        res = np.array([a.update(ti, xi) - b.update(ti, ci) for ti, xi, ci in zip(t, noisy, clean, strict=True)])
        worst = float(np.max(np.abs(res[n + 1:])))
        if bound is not None:
            assert worst < bound
        else:
            expected = 450.0 * steady_state_gain(n, ripple_p)
            assert 20.0 < worst < 60.0
            assert worst == pytest.approx(expected, rel=0.05)


# --- Eqs 5, 8-14 -----------------------------------------------------------------------------------


def test_eq_13_is_the_inverse_of_the_drift_rate_change(ref):
    k = drift_rate_change_per_delta_a(ref)  # dD_dot / d(delta a) = -3 pi a_e / (T_te a_R)
    assert delta_a_for_drift_rate_change_m(-1e-3, 0.0, ref) == pytest.approx(-1e-3 / k, rel=1e-12)
    assert -k * DAY == pytest.approx(8.41, abs=0.01)  # DESIGN.md: 1 m of a -> 8.41 m/day
    assert tangential_dv_mps(1.0, ref) * 1e3 == pytest.approx(0.522, abs=0.001)  # Eq 14, 0.522 mm/s per m


def test_amplitude_law_lands_on_d_min(ref):
    """Eqs 8-12: after Delta a (Eq 13 inverse) the new parabola touches D_min exactly once."""
    rng = np.random.default_rng(1)
    k = drift_rate_change_per_delta_a(ref)
    for _ in range(200):
        d_min = rng.uniform(-4000.0, -50.0)
        d = rng.uniform(d_min + 10.0, 4500.0)
        ddot = rng.uniform(-200.0, 1500.0) / DAY
        a = rng.uniform(5.0, 600.0) / DAY**2
        da = galski_delta_a_m(d, ddot, a, d_min, ref)
        s = ddot + k * da  # D-dot(t_M+)
        assert s == pytest.approx(target_drift_rate_mps(d, a, d_min), rel=1e-12)
        assert s < 0
        assert abs(d - s * s / (2 * a) - d_min) < 1e-6  # minimum of Eq 5 after the burn
        t_min = time_of_minimum_s(s, a)  # Eq 11
        assert predict_drift_m(d, s, a, t_min) == pytest.approx(d_min, abs=1e-6)
    # section 3 scale: a symmetric +-3.9 km cycle at ~40 m/day^2 needs ~190 m (largest reported 175.9 m)
    a = 40.0 / DAY**2
    da = galski_delta_a_m(3900.0, math.sqrt(2 * a * 7800.0), a, -3900.0, ref)
    assert 150.0 < da < 250.0


def run_controller(ctl, d, t_end: float, start: float = 0.0, execute: bool = True):
    cmds = []
    for t in np.arange(start, t_end, DT_C):
        c = ctl.observe(obs(float(t), float(d(t))))
        if c is not None:
            cmds.append((c, ctl.estimate))
            if execute:
                ctl.notify_executed(c, float(t))
    return cmds


def test_commanded_delta_a_on_an_exact_parabola(ref):
    """Closed form through the controller: with lag compensation the first command puts the true
    parabola's minimum at D_min (< 1 m); without it (the paper) the amplitude is what the windows'
    lags predict and the minimum lands above D_min (safe side)."""
    d, v, a = parabola(-500.0, 200.0, 250.0)
    k = drift_rate_change_per_delta_a(ref)
    s = GalskiSettings(1000.0, -1000.0, 3 * HOUR, 6 * HOUR, lag_compensation=True)
    c, est = run_controller(GalskiController(s, ref, ConstantDdot(a)), d, 4 * DAY)[0]
    assert c.reason.startswith(("Eq 6", "Eq 7"))
    slope = v(c.t_s) + k * c.delta_a_m
    assert abs(d(c.t_s) - slope**2 / (2 * a) - s.d_min_m) < one_metre
    # the paper's estimates: Dbar = D(t - tau_D), Dbar-dot = D-dot(t - tau_Ddot), steady-state lags
    p = GalskiSettings(1000.0, -1000.0, 3 * HOUR, 6 * HOUR)
    c2, est2 = run_controller(GalskiController(p, ref, ConstantDdot(a)), d, 4 * DAY)[0]
    n, m = p.n_d, p.n_ddot
    c_d = np.array([1.0] + [(n - 1) / n] * n)
    lag_d = DT_C * np.arange(n + 1)
    tau_d = np.sum(c_d * lag_d) / np.sum(c_d)
    var_d = np.sum(c_d * (lag_d - tau_d) ** 2) / np.sum(c_d)
    tau_dd = tau_d + DT_C / 2 + DT_C * (m - 1) * (m + 1) / (2 * m)
    t = c2.t_s
    d_bar = d(t - tau_d) + 0.5 * a * var_d
    assert est2.d_bar_m == pytest.approx(d_bar, abs=1e-3)
    assert est2.d_dot_bar_mps == pytest.approx(v(t - tau_dd), rel=1e-6)
    expected = (target_drift_rate_mps(d_bar, a, p.d_min_m) - v(t - tau_dd)) / k
    assert c2.delta_a_m == pytest.approx(expected, abs=1e-3)
    landing = d(t) - (v(t) + k * c2.delta_a_m) ** 2 / (2 * a)
    assert landing > p.d_min_m + 50.0  # above D_min: the lag makes the paper's law conservative


def test_triggers_eq_7_one_step_early_and_eq_6_at_d_max(ref):
    d, _, a = parabola(0.0, 300.0, 250.0)
    s = GalskiSettings(1000.0, -1000.0, 3 * HOUR, 6 * HOUR)
    ctl = GalskiController(s, ref, ConstantDdot(a))
    (c, est), *_ = run_controller(ctl, d, 4 * DAY)
    assert c.reason.startswith("Eq 7")
    assert est.d_bar_m <= s.d_max_m < est.predicted_next_m
    # an independent smoother shows Dbar crosses D_max at the next sample (Eq 6 would fire then)
    sm = WeightedMovingAverage(s.n_d)
    bars = {t: sm.update(t, float(d(t))) for t in np.arange(0.0, c.t_s + 2 * DT_C, DT_C)}
    assert bars[c.t_s] == pytest.approx(est.d_bar_m)
    assert bars[c.t_s + DT_C] > s.d_max_m
    # Eq 6 alone: D already above D_max when the warm-up ends (flat D, nothing to predict)
    ctl6 = GalskiController(s, ref, ConstantDdot(a))
    (c6, e6), *_ = run_controller(ctl6, lambda t: 1200.0, 2 * DAY)
    assert c6.reason.startswith("Eq 6") and e6.d_bar_m == pytest.approx(1200.0)
    assert c6.t_s == pytest.approx(s.smoothing_d_s)  # no command before the warm-up (D window full)
    assert c6.delta_a_m == pytest.approx(galski_delta_a_m(1200.0, 0.0, a, -1000.0, ref), rel=1e-9)


def test_n_sigma_lowers_the_threshold(ref):
    d, _, a = parabola(0.0, 300.0, 250.0)
    times = []
    for n_sigma in (0.0, 3.0):
        s = GalskiSettings(1000.0, -1000.0, 3 * HOUR, 6 * HOUR, n_sigma=n_sigma, weighting="inverse_variance")
        ctl = GalskiController(s, ref, ConstantDdot(a))
        for t in np.arange(0.0, 4 * DAY, DT_C):
            c = ctl.observe(obs(float(t), float(d(t)), sigma=150.0))
            if c is not None:
                times.append(c.t_s)
                assert ctl.estimate is not None
                assert ctl.estimate.sigma_m == pytest.approx(150.0 / math.sqrt(s.n_d), rel=0.02)
                break
    assert times[1] < times[0]


def test_lockout_spacing_and_positive_only(ref):
    a = 250.0 / DAY**2
    s = GalskiSettings(1000.0, -1000.0, 3 * HOUR, 6 * HOUR)
    flat = lambda t: 1200.0  # noqa: E731 - above D_max all the time
    ctl = GalskiController(s, ref, ConstantDdot(a))
    cmds = run_controller(ctl, flat, 3 * DAY)
    gaps = np.diff([c.t_s for c, _ in cmds])
    assert len(cmds) >= 2 and np.all(gaps >= s.lockout_s)  # 24 h after each executed maneuver
    assert gaps[0] == pytest.approx(s.lockout_s, abs=DT_C)
    # commands not executed by the simulator: still at most one per orbit
    ctl2 = GalskiController(s, ref, ConstantDdot(a))
    cmds2 = run_controller(ctl2, flat, 1 * DAY, execute=False)
    gaps2 = np.diff([c.t_s for c, _ in cmds2])
    assert np.all(gaps2 >= 2 * math.pi / ref.u_dot) and len(cmds2) > 5
    # above D_max but already falling fast: Eq 13 gives Delta a < 0 -> nothing is commanded
    ctl3 = GalskiController(s, ref, ConstantDdot(a))
    falling = run_controller(ctl3, lambda t: 3000.0 - 3000.0 * t / DAY, 0.5 * DAY)
    assert falling == [] and ctl3.estimate is not None and ctl3.estimate.d_bar_m > s.d_max_m
    # the optional cap
    capped = GalskiController(GalskiSettings(1000.0, -1000.0, 3 * HOUR, 6 * HOUR, max_delta_a_m=5.0), ref,
                              ConstantDdot(a))
    (c, _), *_ = run_controller(capped, flat, 1 * DAY)
    assert c.delta_a_m == 5.0 and "capped" in c.reason


def test_restart_after_a_maneuver(ref):
    s = GalskiSettings(1000.0, -1000.0, 3 * HOUR, 6 * HOUR)
    ctl = GalskiController(s, ref, ConstantDdot(1e-8))
    for t in np.arange(0.0, 0.5 * DAY, DT_C):
        ctl.observe(obs(float(t), 100.0 + float(t) * 1e-3))
    assert ctl.estimate is not None and ctl.estimate.n_d_samples > 100
    ctl.notify_executed(ManeuverCommand(0.5 * DAY, 10.0), 0.5 * DAY)
    ctl.observe(obs(0.5 * DAY + DT_C, -300.0))
    e = ctl.estimate
    assert e.n_d_samples == 1 and e.d_bar_m == -300.0 and math.isnan(e.d_dot_bar_mps)  # S = 0, k = 0
    ctl.observe(obs(0.5 * DAY + 2 * DT_C, -290.0))
    e = ctl.estimate
    assert e.n_ddot_samples == 1 and e.d_dot_bar_mps == pytest.approx(5.0 / DT_C)  # Eq 4 on (Dbar_1 - Dbar_0)


def test_constant_amplitude_law(ref):
    """Ref [1]: same smoothing and triggers, a fixed Delta a (3 m in the moderate +-100 m case)."""
    d, _, a = parabola(0.0, 80.0, 50.0)
    ctl = ConstantAmplitudeController(3.0, 100.0, 8 * HOUR, 20 * HOUR, ref, ConstantDdot(a))
    as_protocol: Controller = ctl  # the simulator drives every law through this interface
    assert as_protocol.name == "constant-amplitude-3m"
    cmds = run_controller(ctl, d, 3 * DAY)
    assert cmds and all(c.delta_a_m == 3.0 for c, _ in cmds)
    assert all("constant amplitude" in c.reason for c, _ in cmds)
    gaps = np.diff([c.t_s for c, _ in cmds])
    assert np.all(gaps >= 8 * HOUR - 1e-6)  # warm-up (the D window) after each restart
    assert ctl.name == "constant-amplitude-3m"


def test_bad_input_is_refused(ref):
    with pytest.raises(InputError, match="d_min_m: 100.0 is outside the allowed range"):
        GalskiSettings(100.0, 100.0, 3 * HOUR, 6 * HOUR)
    with pytest.raises(InputError, match="smoothing_d_s"):
        GalskiSettings(100.0, -100.0, 10.0, 6 * HOUR)
    with pytest.raises(InputError, match="weighting"):
        GalskiSettings(100.0, -100.0, 3 * HOUR, 6 * HOUR, weighting="tukey")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="step_m"):
        ConstantAmplitudeController(-3.0, 100.0, 8 * HOUR, 20 * HOUR, ref)
    ctl = GalskiController(GalskiSettings(100.0, -100.0, 3 * HOUR, 6 * HOUR), ref, ConstantDdot(1e-8))
    ctl.observe(obs(100.0, 1.0))
    with pytest.raises(InputError, match="obs.t_s: 100.0 s is outside the allowed range"):
        ctl.observe(obs(100.0, 1.0))
    with pytest.raises(InputError, match="obs.drift_m"):
        ctl.observe(obs(300.0, float("nan")))
    w = GalskiController(GalskiSettings(100.0, -100.0, 3 * HOUR, 6 * HOUR, weighting="inverse_variance"), ref,
                         ConstantDdot(1e-8))
    with pytest.raises(InputError, match="drift_sigma_m"):
        w.observe(obs(0.0, 1.0, sigma=0.0))


# --- closed loop in the truth propagator -----------------------------------------------------------


def closed_loop(ref, settings: GalskiSettings, f107: float, kp: float, days: float):
    """Noise-free loop: raw D from osculating elements every dt_C, burns by Eq 14 (tangential)."""
    prof = constant(f107, kp, days=int(days) + 3)
    prop = default_truth(satellite_preset("cbers"), prof.start, prof, ref, ForceModel())
    ini = initial_state_on_reference(ref, prof.start)
    ctl = GalskiController(settings, ref, PolynomialDdot(load_cbers_table(), prof))
    st = prop.stepper(ini.y0)
    ts = np.arange(0.0, days * DAY + 1.0, DT_C)
    states = np.empty((ts.size, 6))
    cmds = []
    for j, t in enumerate(ts):
        y = st.states_at(np.array([t]))[0]
        el = nonsingular_arrays(y[None, :])
        d = float(ini.track.drift_m(t, el["raan"][0], el["u"][0]))
        c = ctl.observe(Observation(float(t), d, 0.0, float(el["a"][0]), float(el["ex"][0]), float(el["ey"][0]),
                                    float(el["u"][0])))
        if c is not None:
            st.advance_to(float(t))
            dv = tangential_dv_mps(c.delta_a_m, ref, float(np.linalg.norm(st.y[3:])))
            st.apply_impulse(np.array([0.0, dv, 0.0]))
            y = st.y.copy()
            ctl.notify_executed(c, float(t))
            cmds.append((j, c))
        states[j] = y
    period = 2 * math.pi / ref.u_dot
    el = nonsingular_arrays(states)
    j, c = cmds[0]
    seg = slice(j, None)
    tt = ts[seg]
    dbar = ini.track.drift_m(tt, orbit_average(tt, el["raan"][seg], period), orbit_average(tt, el["u"][seg], period))
    inner = (tt > tt[0] + period / 2) & (tt < tt[-1] - period / 2)
    k = int(np.argmin(dbar[inner]))
    a_pre = orbit_average(ts[:j], el["a"][:j], period)[-int(period / DT_C)]
    a_post = orbit_average(tt, el["a"][seg], period)[int(period / DT_C)]
    return cmds, float(dbar[inner][k]), float(tt[inner][k]), float(tt[inner][-1]), a_post - a_pre


def test_galski_amplitude_in_the_truth_propagator(ref):
    """F10.7 = 250 sfu, Kp 3 (D-ddot ~ 250 m/day^2), band +-1000 m, windows near the paper's 3 h / 6 h
    matched to the 2u ripple, lag compensation on: from the reference state D drifts up, the first
    maneuver is commanded at D_max and the next minimum of orbit-averaged D lands within 5 % of the
    band of D_min (measured ~2.5 %: D-ddot falls ~5 % after the raise, which Eq 12 ignores)."""
    period = 2 * math.pi / ref.u_dot
    s = GalskiSettings(1000.0, -1000.0, ripple_matched_window_s(3 * HOUR, period, DT_C),
                       ripple_matched_window_s(6 * HOUR, period, DT_C), lag_compensation=True)
    cmds, d_low, t_low, t_last, da_real = closed_loop(ref, s, 250.0, 3.0, 9.0)
    band = s.d_max_m - s.d_min_m
    assert len(cmds) == 1
    c = cmds[0][1]
    assert 2.0 * DAY < c.t_s < 3.5 * DAY and 150.0 < c.delta_a_m < 260.0
    assert t_low < t_last - 0.5 * DAY  # a true minimum inside the run, not the end of the arc
    assert abs(d_low - s.d_min_m) < 0.05 * band, (d_low, c.reason)
    assert da_real == pytest.approx(c.delta_a_m, rel=0.05)  # Eq 14 realises the commanded Delta a
    # the paper's law without lag compensation lands above D_min (conservative), by < 15 % of the band
    p = GalskiSettings(1000.0, -1000.0, s.smoothing_d_s, s.smoothing_ddot_s)
    _, d_low_p, _, _, _ = closed_loop(ref, p, 250.0, 3.0, 9.0)
    assert 0.0 < d_low_p - p.d_min_m < 0.15 * band


def test_arc_mode_reduces_to_eq12_for_constant_ddot_and_lands_on_dmin_for_varying() -> None:
    """Generalised Eq 12: constant D-ddot gives Eq 12 exactly; for a D-ddot that varies along the arc,
    integrating D'' = Dddot(t) from D'+ (brute force, fine steps) reaches D_min at its minimum."""
    from planner.ddot import ConstantDdot
    from planner.galski import arc_target_drift_rate_mps, target_drift_rate_mps

    c = 60.0 / 86400.0**2
    exact = target_drift_rate_mps(3900.0, c, -3900.0)
    assert arc_target_drift_rate_mps(3900.0, -3900.0, ConstantDdot(c), 0.0, step_s=600.0) == pytest.approx(
        exact, rel=1e-6)

    class Wavy:
        def ddot_mps2(self, t_s: float) -> float:
            return c * (1.0 + 0.3 * math.sin(2 * math.pi * t_s / (27 * 86400.0)))

    d_plus = arc_target_drift_rate_mps(3900.0, -3900.0, Wavy(), 5 * 86400.0, step_s=600.0)
    dt = 60.0
    d, v, t = 3900.0, d_plus, 5 * 86400.0
    d_low = d
    while v < 0:
        a = Wavy().ddot_mps2(t)
        d += v * dt + 0.5 * a * dt * dt
        v += a * dt
        t += dt
        d_low = min(d_low, d)
    assert d_low == pytest.approx(-3900.0, abs=5.0)
