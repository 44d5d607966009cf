"""Closed-loop simulator, GPS generator and simplified navigator (analytics/).

Short arcs (seconds each). Truth: J2..J6 + exponential drag (Vallado) + Sun/Moon unless stated; the
NRLMSIS table path is exercised elsewhere (tests/models).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from datetime import UTC, datetime

import numpy as np
import pytest

from analytics.closed_loop import SimulationConfig, SimulationResult, simulate
from analytics.gps import GpsReceiver, GpsSettings
from analytics.navigator import NavigatorSettings, osculating_drift
from models import spaceweather as sw
from models.constants import MU_EARTH, R_EARTH
from models.drift import drift_rate_change_per_delta_a
from models.elements import nonsingular_arrays
from models.errors import InputError
from models.propagator import ForceModel, TruthPropagator
from models.reference import design_reference
from models.satellite import preset
from models.truth import initial_state_on_reference
from planner.controller import ManeuverCommand, Observation

EPOCH = datetime(2001, 1, 1, tzinfo=UTC)
REF = design_reference(14, 9, 26, 10.5)
SAT = preset("cbers")
PROFILE = sw.preset("moderate", EPOCH, 40)
EXPO = ForceModel(drag="exponential")
CONSERVATIVE = ForceModel(zonal_degree=6, drag="none", third_body=False)
PERIOD_S = 2 * math.pi / REF.u_dot

# physically named tolerances
one_percent = 0.01
gps_sigma_m = 100.0  # per-axis 1-sigma of the coarse GPS position (Galski & Orlando sec. 2)


# --------------------------------------------------------------------------------------------------
# test controllers (the planner's controllers are tested in tests/planner)
# --------------------------------------------------------------------------------------------------


class NullController:
    name = "null"

    def __init__(self) -> None:
        self.calls = 0

    def observe(self, obs: Observation) -> ManeuverCommand | None:
        self.calls += 1
        return None

    def notify_executed(self, cmd: ManeuverCommand, t_s: float) -> None:
        raise AssertionError("nothing was commanded")


class ScheduledController:
    """Commands fixed maneuvers at given times (first observation at or after each time)."""

    name = "scheduled"

    def __init__(self, commands: list[tuple[float, float, float, float]]) -> None:
        self.todo = sorted(commands)
        self.executed: list[tuple[ManeuverCommand, float]] = []

    def observe(self, obs: Observation) -> ManeuverCommand | None:
        if self.todo and obs.t_s >= self.todo[0][0]:
            _, da, dex, dey = self.todo.pop(0)
            return ManeuverCommand(obs.t_s, da, dex, dey, reason="scheduled")
        return None

    def notify_executed(self, cmd: ManeuverCommand, t_s: float) -> None:
        self.executed.append((cmd, t_s))


class ParabolaController:
    """A minimal Galski-like law for the tests: one-orbit running mean of the raw D, a quadratic fit
    since the last maneuver gives D, D_dot, D_ddot; above d_max, Δa makes the next minimum touch
    d_min (Galski Eqs 12-13 with the drift gain of models/drift.py)."""

    name = "parabola"

    def __init__(self, d_max: float, d_min: float, dt_s: float = 180.0) -> None:
        self.d_max, self.d_min = d_max, d_min
        self.window = int(round(PERIOD_S / dt_s))
        self.raw: list[float] = []
        self.t: list[float] = []
        self.smooth: list[float] = []
        self.gain = drift_rate_change_per_delta_a(REF)  # dD_dot / d(delta a), 1/s
        self.lock_until = 0.0
        self.smoothed_drift_m: float | None = None

    def observe(self, obs: Observation) -> ManeuverCommand | None:
        self.raw.append(obs.drift_m)
        self.t.append(obs.t_s)
        if len(self.raw) < self.window:
            return None
        self.smooth.append(float(np.mean(self.raw[-self.window:])))
        self.smoothed_drift_m = self.smooth[-1]
        ts = np.array(self.t[self.window - 1:]) - 0.5 * PERIOD_S  # running mean lags half an orbit
        if obs.t_s < self.lock_until or ts[-1] - ts[0] < 0.4 * 86400.0:
            return None
        c2, c1, c0 = np.polyfit(ts - obs.t_s, np.array(self.smooth), 2)
        d, d_dot, d_ddot = c0, c1, 2.0 * c2
        if d <= self.d_max or d_ddot <= 0.0:
            return None
        d_dot_after = -math.sqrt(2.0 * d_ddot * (d - self.d_min))
        return ManeuverCommand(obs.t_s, (d_dot_after - d_dot) / self.gain, reason=f"D = {d:.0f} m > D_max")

    def notify_executed(self, cmd: ManeuverCommand, t_s: float) -> None:
        self.raw.clear()
        self.t.clear()
        self.smooth.clear()
        self.lock_until = t_s + 0.5 * 86400.0


def run(config: SimulationConfig, controller: object, satellite=SAT) -> SimulationResult:
    return simulate(config, controller, PROFILE, satellite, REF, EPOCH)  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------------
# GPS generator
# --------------------------------------------------------------------------------------------------


def test_gps_noise_and_steps_have_the_configured_statistics() -> None:
    gps = GpsSettings()
    rx = GpsReceiver(gps, np.random.default_rng(1), np.random.default_rng(2))
    t = np.arange(0.0, 20 * 86400.0, 9.0)
    states = np.zeros((t.size, 6))
    z, b = rx.positions(t, states)
    white = z - b
    assert np.std(white) == pytest.approx(gps.sigma_pos_m, rel=0.02)
    on = np.linalg.norm(b, axis=1) > 0
    assert on.mean() == pytest.approx(gps.duty_cycle, abs=0.05)
    steps = rx.steps(t[-1])
    durations = np.array([e - s for s, e, _ in steps])
    assert durations.min() >= gps.bias_min_s and durations.max() <= gps.bias_max_s
    rms_step = math.sqrt(np.mean([np.sum(v**2) for _, _, v in steps]))
    assert rms_step == pytest.approx(gps.bias_step_m, rel=0.15)
    gaps = np.array([s1 - e0 for (_, e0, _), (s1, _, _) in zip(steps[:-1], steps[1:], strict=True)])
    assert gaps.min() > 0.0  # steps never overlap
    assert np.mean(gaps) == pytest.approx(3600.0 / gps.bias_rate_per_h, rel=0.15)


@pytest.mark.parametrize("kwargs, field", [
    ({"bias_step_m": 100.0, "bias_rate_per_h": 0.0}, "bias_step_m"),
    ({"bias_step_m": 0.0, "bias_rate_per_h": 2.0}, "bias_rate_per_h"),
    ({"bias_min_s": 900.0, "bias_max_s": 60.0}, "bias_min_s"),
    ({"sigma_pos_m": -1.0}, "sigma_pos_m"),
    ({"sigma_vel_mps": math.nan}, "sigma_vel_mps"),
])
def test_gps_settings_reject_inconsistent_values(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(InputError, match=field):
        GpsSettings(**kwargs)


# --------------------------------------------------------------------------------------------------
# navigator
# --------------------------------------------------------------------------------------------------


def test_compiled_elements_match_models_elements() -> None:
    ini = initial_state_on_reference(REF, EPOCH)
    states = TruthPropagator(EXPO, SAT, EPOCH).propagate(ini.y0, np.linspace(0, 2 * PERIOD_S, 40))[0]
    states[:, :3] += 3e3  # off the reference, so D is not ~0
    t = np.linspace(0, 2 * PERIOD_S, 40)
    el = nonsingular_arrays(states)
    d_ref = ini.track.drift_m(t, el["raan"], el["u"])
    c = np.array([MU_EARTH, R_EARTH, ini.track.raan0_rad, REF.raan_dot, ini.track.u0_rad, REF.u_dot,
                  REF.revs_per_day])
    for k in range(t.size):
        d, sig, a, ex, ey, u = osculating_drift(states[k], t[k], c)
        assert d == pytest.approx(d_ref[k], abs=1e-6)
        assert sig == 0.0
        assert a == pytest.approx(el["a"][k], rel=1e-13)
        assert (ex, ey) == pytest.approx((el["ex"][k], el["ey"][k]), abs=1e-13)
        assert math.remainder(u - el["u"][k], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("every_fix", [False, True])
def test_navigator_error_is_well_below_the_raw_gps_error(every_fix: bool) -> None:
    """Per-axis position RMS of the estimate < 50 % of the 100 m GPS sigma (after a 6 h warm-up), both
    when the filter takes one fix per Δt_C = 180 s (the default) and every 9 s fix."""
    cfg = SimulationConfig(days=1.0, deadband_m=4000.0, force_model=EXPO, nav_every_fix=every_fix, seed=3)
    res = run(cfg, NullController())
    s = res.summary
    per_axis_nav = s["nav_position_rms_m"] / math.sqrt(3.0)
    assert s["gps_position_rms_m"] / math.sqrt(3.0) > gps_sigma_m  # white noise + steps
    assert per_axis_nav < 0.5 * gps_sigma_m
    assert s["nav_position_rms_m"] < 0.5 * s["gps_position_rms_m"]
    # the D the controller sees: raw GPS would give ~km errors (1 m/s normal -> ~850 m)
    assert s["est_drift_rms_error_m"] < 60.0
    settled = res.samples.t_s > 0.25 * 86400
    err = res.samples.est_drift_m[settled] - res.samples.raw_true_drift_m[settled]
    ratio = np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(res.samples.est_sigma_m[settled] ** 2))
    # the reported sigma is of the right size; with every 9 s fix the J2..J6 filter is conservative
    # (actual error ~1/8 of its sigma), with one fix per 180 s close to consistent
    assert (0.1 if every_fix else 0.2) < ratio < 3.0


def test_sun_and_moon_in_the_filter_dynamics_cut_the_drift_error() -> None:
    """The truth has the Sun and Moon (models/forces.py); a J2..J6 filter must forget them through process
    noise (1e-8 m²/s³ is its best tuning, analytics/navigator.py), with them in the dynamics the default
    1e-10 holds the estimate along (it converges in ~3 days from one GPS fix). Reference: the truth
    propagator's raw D over days 3-5."""
    rms = {}
    for third_body, psd in ((False, 1e-8), (True, 1e-10)):
        nav = NavigatorSettings.matching(GpsSettings(), accel_psd=psd, third_body=third_body)
        cfg = SimulationConfig(days=5.0, deadband_m=4000.0, force_model=EXPO, navigator=nav, seed=5)
        smp = run(cfg, NullController()).samples
        ok = smp.t_s > 3.0 * 86400
        rms[third_body] = float(np.sqrt(np.mean((smp.est_drift_m[ok] - smp.raw_true_drift_m[ok]) ** 2)))
    assert rms[True] < 4.0  # m: well inside a ±100 m dead-band's margins
    assert rms[True] < 0.5 * rms[False]


def test_navigator_with_third_body_needs_the_epoch() -> None:
    from analytics.navigator import Navigator

    with pytest.raises(InputError, match="epoch_jd_tt"):
        Navigator(NavigatorSettings(third_body=True))
    with pytest.raises(InputError, match="navigator.third_body"):
        NavigatorSettings(third_body=1)  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------------
# loop behaviour
# --------------------------------------------------------------------------------------------------


def test_raw_estimated_drift_has_the_j2_ripple() -> None:
    cfg = SimulationConfig(days=1.0, deadband_m=4000.0, force_model=EXPO, record_interval_s=180.0)
    fractions: list[float] = []
    res = simulate(cfg, NullController(), PROFILE, SAT, REF, EPOCH, progress=fractions.append)  # type: ignore[arg-type]
    assert fractions[0] == 0.0 and fractions[-1] == 1.0 and fractions == sorted(fractions)
    smp = res.samples
    ripple_true = smp.raw_true_drift_m - smp.true_drift_m
    ripple_est = smp.est_drift_m - smp.true_drift_m
    # J2 short-period terms of RAAN and u: a few hundred metres peak to peak, twice per orbit
    assert 200.0 < np.ptp(ripple_true) < 1500.0
    assert np.std(ripple_est[smp.t_s > 0.25 * 86400]) > 50.0
    spec = np.abs(np.fft.rfft(ripple_true - ripple_true.mean()))
    freq = np.fft.rfftfreq(ripple_true.size, 180.0)
    assert abs(freq[np.argmax(spec)] * PERIOD_S - 2.0) < 0.1
    # the evaluation's averaged D is smooth: no ripple left at the 1 m level over a day
    fit = np.polyval(np.polyfit(smp.t_s, smp.true_drift_m, 3), smp.t_s)
    assert np.max(np.abs(smp.true_drift_m - fit)[smp.t_s > PERIOD_S]) < 1.0


def test_noise_free_loop_keeps_drift_inside_the_band() -> None:
    """Heavy drag (300 m^2 drag area) makes D leave a ±1 km band within two days; the test controller,
    fed raw D from the truth, keeps the orbit-averaged truth D inside over five days."""
    heavy = replace(SAT, drag_area_m2=300.0)
    cfg = SimulationConfig(days=5.0, deadband_m=1000.0, force_model=EXPO, navigation=False)
    free = run(cfg, NullController(), heavy)
    assert free.summary["max_drift_m"] > 1000.0
    ctl = ParabolaController(d_max=700.0, d_min=-700.0)
    res = run(cfg, ctl, heavy)
    s = res.summary
    assert s["maneuver_count"] >= 1
    assert s["time_outside_band_s"] == 0.0
    assert -1000.0 < s["min_drift_m"] and s["max_drift_m"] < 1000.0
    assert all(m.delta_a_cmd_m > 0 for m in res.maneuvers)
    assert s["propellant_kg"] > 0 and s["final_mass_kg"] == pytest.approx(SAT.mass_kg - s["propellant_kg"])
    assert np.isfinite(res.series.smoothed_drift_m[-10:]).all()


def test_run_is_bit_identical_for_a_seed_and_differs_for_another() -> None:
    def once(seed: int) -> SimulationResult:
        cfg = SimulationConfig(days=1.0, deadband_m=4000.0, force_model=EXPO, seed=seed,
                               magnitude_error_pct=5.0, pointing_error_deg=1.0, timing_error_s=2.0)
        return run(cfg, ScheduledController([(8 * 3600.0, 50.0, 0.0, 0.0)]))

    a, b, c = once(7), once(7), once(8)
    for name in ("est_drift_m", "est_sigma_m", "true_drift_m"):
        assert np.array_equal(getattr(a.samples, name), getattr(b.samples, name))
    assert a.maneuvers == b.maneuvers
    assert {k: v for k, v in a.summary.items() if k != "wall_s"} == \
        {k: v for k, v in b.summary.items() if k != "wall_s"}
    assert not np.array_equal(a.samples.est_drift_m, c.samples.est_drift_m)
    assert a.maneuvers[0].dv_exec_mps != c.maneuvers[0].dv_exec_mps
    assert a.provenance["seed"] == 7 and "exponential" in a.provenance["force_model"]
    assert json.loads(json.dumps(a.to_dict()))["maneuvers"][0]["reason"] == "scheduled"


# --------------------------------------------------------------------------------------------------
# bad input: InputError naming the field, before any propagation
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, field", [
    ({"days": 0.0}, "days"),
    ({"days": -3.0}, "days"),
    ({"days": math.inf}, "days"),
    ({"deadband_m": 0.0}, "deadband_m"),
    ({"deadband_m": -100.0}, "deadband_m"),
    ({"dt_c_s": 0.0}, "dt_c_s"),
    ({"record_interval_s": 1000.0}, "record_interval_s"),
    ({"gps": GpsSettings(sigma_pos_m=0.0, sigma_vel_mps=0.0, bias_step_m=0.0, bias_rate_per_h=0.0)},
     "sigma_pos_m"),
    ({"navigation": False, "nav_every_fix": True}, "nav_every_fix"),
    ({"nav_every_fix": True, "gps": GpsSettings(interval_s=7.0)}, "interval_s"),
    ({"magnitude_error_pct": -1.0}, "magnitude_error_pct"),
    ({"seed": -1}, "seed"),
])
def test_bad_config_raises_input_error(kwargs: dict[str, object], field: str) -> None:
    base: dict[str, object] = {"days": 1.0, "deadband_m": 100.0}
    base.update(kwargs)
    with pytest.raises(InputError, match=field):
        SimulationConfig(**base)  # type: ignore[arg-type]


def test_uncovered_profiles_raise_before_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    import analytics.closed_loop as cl

    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("the truth must not be built for bad input")

    monkeypatch.setattr(cl, "default_truth", boom)
    ctl = NullController()
    cfg = SimulationConfig(days=20.0, deadband_m=100.0, force_model=EXPO)
    short = sw.preset("moderate", EPOCH, 10)
    with pytest.raises(InputError, match="truth_profile"):
        simulate(cfg, ctl, short, SAT, REF, EPOCH)
    with pytest.raises(InputError, match="forecast_profile"):
        simulate(cfg, ctl, PROFILE, SAT, REF, EPOCH, forecast_profile=short)
    ctl_with_forecast = NullController()
    ctl_with_forecast.forecast = short  # type: ignore[attr-defined]
    with pytest.raises(InputError, match="controller.forecast"):
        simulate(cfg, ctl_with_forecast, PROFILE, SAT, REF, EPOCH)
    with pytest.raises(InputError, match="truth_profile"):  # NRLMSIS truth needs a profile
        simulate(replace(cfg, force_model=ForceModel()), ctl, None, SAT, REF, EPOCH)
    late = datetime(2001, 1, 25, tzinfo=UTC)  # profile covers 40 days from 2001-01-01
    with pytest.raises(InputError, match="truth_profile"):
        simulate(cfg, ctl, PROFILE, SAT, REF, late)
    assert ctl.calls == 0 and ctl_with_forecast.calls == 0


# --------------------------------------------------------------------------------------------------
# maneuver execution
# --------------------------------------------------------------------------------------------------


def _mean_a_jump(res: SimulationResult) -> tuple[float, float]:
    """Orbit-averaged truth a: (value one to two orbits after the burn) - (one to two orbits before)."""
    m = res.maneuvers[0]
    t, a = res.series.t_s, res.series.mean_a_m
    before = a[(t < m.t_exec_s - PERIOD_S) & (t > m.t_exec_s - 2 * PERIOD_S)]
    after = a[(t > m.t_end_s + PERIOD_S) & (t < m.t_end_s + 2 * PERIOD_S)]
    return float(np.mean(after) - np.mean(before)), m.realised_delta_a_m


@pytest.mark.parametrize("delta_a_m", [100.0, 2000.0])
def test_commanded_delta_a_raises_mean_a_by_delta_a(delta_a_m: float) -> None:
    """Zero execution errors, conservative J2..J6 truth: the orbit-averaged a rises by Δa within 1 %.
    2000 m needs ~75 s of 20 N thrust: it runs as a finite arc of two impulses."""
    cfg = SimulationConfig(days=1.0, deadband_m=1e5, force_model=CONSERVATIVE, navigation=False,
                           record_interval_s=180.0)
    ctl = ScheduledController([(0.4 * 86400.0, delta_a_m, 0.0, 0.0)])
    res = run(cfg, ctl)
    assert len(res.maneuvers) == 1 and len(ctl.executed) == 1
    m = res.maneuvers[0]
    assert m.n_impulses == (1 if delta_a_m < 1000 else 2)
    jump, realised = _mean_a_jump(res)
    assert jump == pytest.approx(delta_a_m, rel=one_percent)
    assert realised == pytest.approx(delta_a_m, rel=one_percent)
    v = math.sqrt(MU_EARTH / REF.a_m)
    # Galski Eq 14 with V the osculating speed at the burn (differs from sqrt(mu/a_R) by O(e, J2))
    assert m.dv_exec_mps == pytest.approx(v * delta_a_m / (2 * REF.a_m), rel=5e-3)
    assert m.propellant_kg == pytest.approx(SAT.mass_kg - res.summary["final_mass_kg"])


def test_two_burn_command_changes_a_and_eccentricity_vector() -> None:
    """Kuga Eqs 46-53 pair: mean a and the mean e-vector change as commanded (relative to the same run
    without the maneuver, which removes the natural rotation of e about the frozen point)."""
    da, dex, dey = 100.0, 1.0e-5, -0.6e-5
    cfg = SimulationConfig(days=1.0, deadband_m=1e5, force_model=CONSERVATIVE, navigation=False,
                           record_interval_s=180.0)
    ctl = ScheduledController([(0.4 * 86400.0, da, dex, dey)])
    res = run(cfg, ctl)
    free = run(cfg, ScheduledController([]))
    m = res.maneuvers[0]
    assert m.kind == "two-burn" and m.n_impulses == 2 and len(ctl.executed) == 1
    assert m.t_end_s - m.t_exec_s == pytest.approx(0.5 * PERIOD_S, rel=0.02)  # Δu = π
    after = res.series.t_s > m.t_end_s + PERIOD_S
    d_a = (res.series.mean_a_m - free.series.mean_a_m)[after]
    d_e = np.stack([(res.series.ex - free.series.ex)[after], (res.series.ey - free.series.ey)[after]])
    assert np.mean(d_a) == pytest.approx(da, rel=one_percent)
    assert np.max(np.hypot(d_e[0] - dex, d_e[1] - dey)) < 0.05 * math.hypot(dex, dey)
    assert m.dv_exec_mps == pytest.approx(math.sqrt(MU_EARTH / REF.a_m) * da / (2 * REF.a_m), rel=5e-3)


def test_execution_errors_and_navigation_are_applied() -> None:
    """With 10 % magnitude errors the executed ΔV differs from the commanded one; the navigator
    re-converges after the burn (estimate error stays well below the GPS error)."""
    cfg = SimulationConfig(days=1.0, deadband_m=4000.0, force_model=EXPO, magnitude_error_pct=10.0,
                           pointing_error_deg=2.0, seed=11)
    res = run(cfg, ScheduledController([(8 * 3600.0, 200.0, 0.0, 0.0)]))
    m = res.maneuvers[0]
    assert m.dv_exec_mps != pytest.approx(m.dv_cmd_mps, rel=1e-6)
    assert abs(m.dv_exec_mps / m.dv_cmd_mps - 1.0) < 0.5
    assert m.realised_delta_a_m == pytest.approx(200.0 * m.dv_exec_mps / m.dv_cmd_mps, rel=0.03)
    assert res.summary["nav_position_rms_m"] < 0.5 * res.summary["gps_position_rms_m"]


def test_navigator_settings_follow_the_gps_model() -> None:
    nav = NavigatorSettings.matching(GpsSettings(sigma_pos_m=30.0, bias_step_m=50.0, bias_min_s=60.0,
                                                 bias_max_s=300.0))
    assert nav.sigma_pos_m == 30.0 and nav.bias_tau_s == 180.0
    assert nav.bias_sigma_m == pytest.approx(50.0 / math.sqrt(3.0))
    with pytest.raises(InputError, match="navigator.accel_psd"):
        NavigatorSettings(accel_psd=-1.0)


def test_plots_are_written(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from analytics.plots import plot_result

    heavy = replace(SAT, drag_area_m2=300.0)
    cfg = SimulationConfig(days=3.0, deadband_m=1000.0, force_model=EXPO, navigation=False)
    res = run(cfg, ParabolaController(d_max=700.0, d_min=-700.0), heavy)
    paths = plot_result(res, tmp_path, prefix="heavy", limits_m=(700.0, -700.0))
    for p in paths.values():
        assert p.exists() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    from analytics.plots import plot_drift

    with pytest.raises(InputError, match="png"):
        plot_drift(res, tmp_path / "drift.pdf")


def _trapezoid_running_mean(t: np.ndarray, x: np.ndarray, period: float) -> np.ndarray:
    """Centred one-period mean by the trapezoid rule on a fine grid (reference for the test)."""
    c = np.concatenate(([0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t))))
    lo = np.clip(t - period / 2, t[0], t[-1] - period)
    return (np.interp(lo + period, t, c) - np.interp(lo, t, c)) / period


def test_spline_orbit_average_at_dt_c_matches_fine_sampling() -> None:
    """The evaluation averages the truth sampled every 180 s with a cubic-spline integral; against the
    trapezoid one-orbit mean of 10 s samples the difference is far below a metre for D (±200 m ripple)
    and for a (±9 km J2 short-period term); the trapezoid rule at 180 s would be off by ~1 m in a."""
    from analytics.closed_loop import _continuous_drift, _window_average

    ini = initial_state_on_reference(REF, EPOCH)
    fine_t = np.arange(0.0, 86400.0 + 1.0, 10.0)
    fine = TruthPropagator(EXPO, SAT, EPOCH).propagate(ini.y0, fine_t)[0]
    coarse_t = fine_t[::18]  # 180 s
    el_f, el_c = nonsingular_arrays(fine), nonsingular_arrays(fine[::18])
    d_f = _trapezoid_running_mean(fine_t, _continuous_drift(ini.track, fine_t, el_f["raan"], el_f["u"]), PERIOD_S)
    d_c = _window_average(coarse_t, _continuous_drift(ini.track, coarse_t, el_c["raan"], el_c["u"]), PERIOD_S,
                          coarse_t)
    a_f = _trapezoid_running_mean(fine_t, el_f["a"], PERIOD_S)
    a_c = _window_average(coarse_t, el_c["a"], PERIOD_S, coarse_t)
    a_trap = _trapezoid_running_mean(coarse_t, el_c["a"], PERIOD_S)
    inner = (coarse_t > PERIOD_S) & (coarse_t < coarse_t[-1] - PERIOD_S)  # centred windows
    assert np.ptp(el_c["a"]) > 10e3  # the short-period term that has to vanish
    assert np.max(np.abs(d_c - d_f[::18])[inner]) < 0.1
    assert np.max(np.abs(a_c - a_f[::18])[inner]) < 0.1
    assert np.max(np.abs(a_trap - a_f[::18])[inner]) > 0.3  # why the spline: the cheap rule is not enough


def test_navigator_dynamics_match_the_truth_with_sun_and_moon_from_a_later_time() -> None:
    """The Sun and Moon's effect on the filter's prediction, started 20 days after the epoch, equals the
    truth propagator's (its DOP853 with J2..J6 + Sun + Moon minus J2..J6 alone, from the same state): a
    wrong time argument of the ephemerides would change the lunar tide (tens of metres over 2 h). The
    difference of differences cancels the RK4's own truncation error, common to both filters."""
    from analytics.navigator import Navigator
    from models import forces as F
    from models.truth import initial_state_on_reference

    t0, dt = 20 * 86400.0, 7200.0
    full = ForceModel(zonal_degree=6, drag="none", third_body=True)
    y0 = initial_state_on_reference(REF, EPOCH).y0
    y_t0 = TruthPropagator(full, SAT, EPOCH).stepper(y0, 0.0).states_at(np.array([t0]))[0]
    end = {}
    for tb in (True, False):
        truth = TruthPropagator(replace(full, third_body=tb), SAT, EPOCH)
        st = truth.stepper(y_t0, t0)
        nav = Navigator(NavigatorSettings(third_body=tb), float(truth.params[F.P_JD0]))
        nav.initialise(t0, y_t0[:3], y_t0[3:])
        nav.predict_to(t0 + dt)
        end[tb] = (st.states_at(np.array([t0 + dt]))[0][:3], nav.state[:3])
    effect_truth = end[True][0] - end[False][0]
    effect_nav = end[True][1] - end[False][1]
    assert np.linalg.norm(effect_truth) > 5.0  # m: the Sun and Moon matter over 2 h
    assert np.linalg.norm(effect_nav - effect_truth) < 0.02 * np.linalg.norm(effect_truth)


def test_compiled_kalman_update_and_time_update_match_the_textbook_matrix_forms() -> None:
    """The navigator's written-out update and time update against the matrix formulas (Brown & Hwang,
    *Introduction to Random Signals and Applied Kalman Filtering*, 4th ed., Eqs 4.2.17 and 4.2.27: K = P H^T
    (H P H^T + R)^-1, Joseph form P+ = (I - K H) P (I - K H)^T + K R K^T; P- = F P F^T + Q) with numpy's
    dense products, H = [I 0 I], F = diag(Phi, beta I)."""
    from analytics.navigator import _predict, _rk4_stm, _update, gravity_params

    rng = np.random.default_rng(7)
    a = rng.standard_normal((9, 9))
    P0 = a @ a.T * 1e3 + np.eye(9) * 10.0
    x0 = np.concatenate([initial_state_on_reference(REF, EPOCH).y0, rng.standard_normal(3) * 30.0])
    z = x0[:3] + x0[6:] + rng.standard_normal(3) * 100.0
    sig_z = 100.0
    x, P = x0.copy(), P0.copy()
    _update(x, P, z, sig_z)
    H = np.hstack([np.eye(3), np.zeros((3, 3)), np.eye(3)])
    K = P0 @ H.T @ np.linalg.inv(H @ P0 @ H.T + sig_z**2 * np.eye(3))
    ikh = np.eye(9) - K @ H
    assert np.allclose(x, x0 + K @ (z - H @ x0), rtol=1e-12, atol=1e-9)
    assert np.allclose(P, ikh @ P0 @ ikh.T + sig_z**2 * K @ K.T, rtol=1e-10, atol=1e-9)
    # time update: F P F^T + Q with the filter's own transition matrix
    p = gravity_params(6)
    dt, q_acc, tau_b, sig_b = 180.0, 1e-10, 480.0, 57.0
    x, P = x0.copy(), P0.copy()
    _predict(x, P, 0.0, dt, p, 60.0, q_acc, tau_b, sig_b)
    y, phi = _rk4_stm(x0[:6], 0.0, dt, p, 60.0)
    beta = math.exp(-dt / tau_b)
    F = np.eye(9)
    F[:6, :6] = phi
    F[6:, 6:] *= beta
    Q = np.zeros((9, 9))
    Q[:3, :3] = np.eye(3) * q_acc * dt**3 / 3
    Q[:3, 3:6] = Q[3:6, :3] = np.eye(3) * q_acc * dt**2 / 2
    Q[3:6, 3:6] = np.eye(3) * q_acc * dt
    Q[6:, 6:] = np.eye(3) * sig_b**2 * (1 - beta**2)
    assert np.allclose(x[:6], y, rtol=0, atol=1e-9) and np.allclose(x[6:], beta * x0[6:], rtol=1e-15)
    assert np.allclose(P, F @ P0 @ F.T + Q, rtol=1e-10, atol=1e-9)


def test_the_sun_and_moon_quadratic_matches_the_ephemerides_inside_a_control_step() -> None:
    """The filter reads the Sun and Moon from a quadratic through three ephemeris evaluations per 180 s:
    within 1 m of the analytic ephemerides (models.ephemeris) at the intermediate stage times."""
    from analytics.navigator import _third_body
    from models import forces as F
    from models.ephemeris import moon_position_m, sun_position_m

    p = np.zeros(F.N_PARAMS)
    p[F.P_THIRD] = 1.0
    jd0 = 2451910.5 + 17.3
    nodes = np.array([np.concatenate([sun_position_m(jd0 + q * 90.0 / 86400.0),
                                      moon_position_m(jd0 + q * 90.0 / 86400.0)]) for q in range(3)])
    sun, moon = np.empty(3), np.empty(3)
    for u in (0.1, 1 / 6, 0.5, 0.77, 5 / 6):
        _third_body(u, nodes, p, sun, moon)
        jd = jd0 + u * 180.0 / 86400.0
        assert np.linalg.norm(sun - sun_position_m(jd)) < 1.0
        assert np.linalg.norm(moon - moon_position_m(jd)) < 1.0


class _LateCommander:
    """Commands a pure Δa burn at fixed times (to exercise the closed loop's steps computed ahead)."""

    name = "late"

    def __init__(self, times_s: tuple[float, ...], delta_a_m: float) -> None:
        self.times = list(times_s)
        self.delta_a_m = delta_a_m
        self.executed: list[float] = []
        self.seen: list[tuple[float, float]] = []

    def observe(self, obs: Observation) -> ManeuverCommand | None:
        self.seen.append((obs.t_s, obs.drift_m))
        if self.times and obs.t_s >= self.times[0]:
            self.times.pop(0)
            return ManeuverCommand(obs.t_s, self.delta_a_m, 0.0, 0.0, "test")
        return None

    def notify_executed(self, cmd: ManeuverCommand, t_s: float) -> None:
        self.executed.append(t_s)


def test_steps_computed_ahead_equal_the_step_by_step_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    """The loop computes steps ahead from the truth's dense output (GPS, navigator, observations in one
    compiled call) and rolls back at a command. Reference: the same run with that switched off (one step at a
    time): identical samples, maneuvers and observations, with commands inside what was computed ahead."""
    import analytics.closed_loop as cl

    cfg = SimulationConfig(days=1.5, deadband_m=4000.0, force_model=EXPO, seed=4, magnitude_error_pct=2.0)
    runs = []
    for block in (True, False):
        if not block:
            monkeypatch.setattr(cl._Loop, "block_steps", lambda self, k, n, t: 0)
        ctl = _LateCommander((0.4 * 86400.0 + 7.0, 0.9 * 86400.0 + 100.0), 5.0)
        runs.append((run(cfg, ctl), ctl))
    (a, ca_), (b, cb) = runs
    assert len(a.maneuvers) == 2 and a.maneuvers == b.maneuvers
    assert ca_.seen == cb.seen and ca_.executed == cb.executed
    for name in ("true_drift_m", "est_drift_m", "est_sigma_m"):
        assert np.array_equal(getattr(a.samples, name), getattr(b.samples, name))
    assert a.summary["gps_position_rms_m"] == pytest.approx(b.summary["gps_position_rms_m"], rel=1e-12)


@pytest.mark.parametrize("kind, dex", [("tangential", 0.0), ("two-burn", 1.0e-5)])
def test_drift_rate_jump_per_commanded_delta_a_is_the_mean_element_models(kind: str, dex: float) -> None:
    """Issue 15: the closed-loop executor was said to give a Ḋ jump 2 % larger per commanded Δa than the
    mean-element model. Measured here on the conservative J2..J6 truth (no drag, no third body: D is a straight line
    between burns), by lines fitted to the orbit-averaged truth D from 2 orbits to 1 day on either side of the burn:
    the jump per commanded Δa is the mean-element model's dḊ/dΔa (``planner.prediction.drift_gain_from_mean_model``,
    J2 dependence of Ω̇ and u̇ on a) within 0.3 %, for a single tangential burn (which also moves e by ~Δa/a) and for
    a Kuga pair; Galski's Eq 13 (``models.drift.drift_rate_change_per_delta_a``) is 0.48 % below it. The 2 % is not
    in the executor: measured against the *realised* Δa of a run with drag, the orbit-averaged a across the burn is
    biased low by the decay inside its averaging windows (0.6-1.1 % for 100-m burns at moderate activity)."""
    from models.truth import mean_element_model
    from planner.prediction import drift_gain_from_mean_model

    da = 100.0
    cfg = SimulationConfig(days=3.0, deadband_m=1e6, force_model=CONSERVATIVE, navigation=False)
    res = run(cfg, ScheduledController([(1.5 * 86400.0, da, dex, 0.0)]))
    m = res.maneuvers[0]
    assert m.kind == kind
    t, d = res.samples.t_s, res.samples.true_drift_m
    before = (t > m.t_exec_s - 86400.0) & (t < m.t_exec_s - 2 * PERIOD_S)
    after = (t > m.t_end_s + 2 * PERIOD_S) & (t < m.t_end_s + 86400.0)
    jump = np.polyfit(t[after], d[after], 1)[0] - np.polyfit(t[before], d[before], 1)[0]
    prop = TruthPropagator(CONSERVATIVE, SAT, EPOCH)
    mp, ini = mean_element_model(prop, REF)
    gain = drift_gain_from_mean_model(mp, REF, np.array(ini.mean.as_array()))
    assert jump / da == pytest.approx(gain, rel=3e-3)
    assert drift_rate_change_per_delta_a(REF) == pytest.approx(gain, rel=6e-3)
