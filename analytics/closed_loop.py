"""Closed-loop simulation of ground-track maintenance: Galski & Orlando's Figure 1 loop.

Every Δt_C (default 180 s):

1. *Orbit simulation*: the truth state from the Cowell propagator (models/propagator.Stepper), with the
   executed impulses applied at their exact epochs.
2. *GPS navigation solution*: a fix with white noise and systematic steps (analytics/gps.py).
3. *Simplified navigator*: Kalman update with the fix (analytics/navigator.py). With
   ``navigation=False`` (noise-free mode) the truth state is used directly.
4. *Raw observation of D* (Eq 1) from the estimate's osculating RAAN and mean argument of latitude,
   with a 1-sigma from the navigator covariance (linearised, central differences).
5. *Maneuver determination*: ``controller.observe`` (smoothing, prediction, triggers are the
   controller's business; planner/controller.py).
6. *Maneuver application*: a pure Δa command is one tangential burn ``ΔV = V Δa / (2 a_R)`` (Galski
   Eq 14; V the estimated speed) started now; a command with Δe is the two-burn pair of
   planner/two_burn.py, executed at the next passes of u1 and u2 predicted from the estimate. A burn
   lasting longer than ``max_impulse_arc_s`` (thrust and Isp of the satellite) is split into equal
   impulses at the centres of equal sub-arcs. Execution errors (magnitude, pointing, timing) are
   drawn per burn; the navigator applies the *commanded* impulse and inflates its covariance. The
   truth books the propellant (rocket equation, mass updated); ``controller.notify_executed`` is
   called after the last impulse of a command.

Evaluation uses the *truth*: D is the one-orbit running mean of the raw truth D (equal to Eq 1 of
the orbit-averaged elements, D being linear in RAAN and u), computed after the run from the truth
states at every Δt_C by integrating a cubic spline through them (error << 1 m for the ±200 m
short-period ripple at 180 s spacing). The truth is propagated half an orbit past the end so the
last window is centred. Mean a, e_x, e_y are one-orbit means of the osculating values, computed per
segment between burns (one-sided windows next to a burn) so that a burn's jump is not smeared.

Speed (issue 18): while no impulse is pending, the steps whose fixes the truth's dense output already covers
(``Stepper.dense_until_s``) are computed ahead in one go: truth states, GPS fixes (the noise stream drawn in
chunks, the same numbers in the same order), the navigator and the observations in one compiled call
(``Navigator.process_steps``); the controller still sees one observation per step, and a command that leaves
impulses pending ends the block there (the navigator goes back to its state after that step). The result is
the step-by-step loop's, bit for bit (tests/analytics/test_closed_loop.py).

Simplifications (see the module's tests and the report of benchmarks):
* the navigator processes one fix per Δt_C by default (``nav_every_fix=True`` processes every GPS
  fix, at 20x the cost); the estimate error stays well below the raw GPS error either way;
* a command arriving while another one's impulses are pending is rejected (counted);
* impulses still pending at the end of the run are not executed (counted);
* a timing error can only delay a burn commanded for "now" (half-normal delay).

Size (~800 lines, ~50 of them this docstring): Galski & Orlando's loop (``_Loop``), its configuration
(``SimulationConfig``) and its results (``SimulationResult`` and the series) in one module: the result's series
are the loop's records and the evaluation helpers (``_continuous_drift``, ``_segment_average``) read them; the
blocked fast path and the step-by-step path (while impulses are pending) must stay bit-identical
(tests/analytics/test_closed_loop.py), which is easier to keep with both in one place.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, is_dataclass
from datetime import datetime
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from analytics.gps import GpsReceiver, GpsSettings
from analytics.navigator import Navigator, NavigatorSettings, _observe
from models import forces as F
from models.constants import MU_EARTH, R_EARTH
from models.drift import ReferenceTrack
from models.elements import nonsingular_arrays
from models.errors import InputError
from models.propagator import ForceModel, Stepper, TruthPropagator, orbit_average, rtn_basis
from models.reference import ReferenceOrbit
from models.satellite import Satellite, burn_duration_s
from models.spaceweather import SolarProfile
from models.truth import default_truth, initial_state_on_reference
from models.versions import package_versions
from planner.controller import Controller, ManeuverCommand, Observation
from planner.two_burn import single_tangential, two_burn

__all__ = ["ExecutedManeuver", "NodeBurnCommand", "RecordSeries", "SampleSeries", "SimulationConfig",
           "SimulationResult", "simulate"]

ProgressCallback = Callable[[float], None]
TWO_PI = 2.0 * math.pi
_MIN_EXEC_SIGMA_PCT = 0.5  # %, floor of the magnitude uncertainty the navigator assumes for a burn
_MIN_EXEC_SIGMA_DEG = 0.1  # deg, floor of the pointing uncertainty the navigator assumes
_BLOCK_STEPS = 960  # control steps computed ahead at most (2 days at 180 s)


def _check(name: str, value: object, lo: float, hi: float, unit: str, lo_open: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    if not (ok and math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi):
        rng = f"({lo:g}, {hi:g}]" if lo_open else f"[{lo:g}, {hi:g}]"
        raise InputError(f"{name}: {value!r} is outside the allowed range {rng} {unit}".rstrip())
    return v


@dataclass(frozen=True)
class SimulationConfig:
    """Settings of one closed-loop run (validated on construction; InputError names the field)."""

    days: float
    deadband_m: float  # requirement: |D| <= deadband_m (evaluation only; the controller has its limits)
    dt_c_s: float = 180.0  # control / observation interval Δt_C
    gps: GpsSettings = field(default_factory=GpsSettings)
    navigation: bool = True  # False: noise-free mode, the controller sees the truth state
    navigator: NavigatorSettings | None = None  # None: tuned to ``gps`` (NavigatorSettings.matching)
    nav_every_fix: bool = False  # True: the navigator processes every GPS fix (gps.interval_s)
    nav_warmup_s: float = 21600.0  # with navigation: no observations to the controller before this
    magnitude_error_pct: float = 0.0  # 1-sigma burn magnitude error, % of |ΔV|
    pointing_error_deg: float = 0.0  # 1-sigma pointing error per axis (radial, normal), deg
    timing_error_s: float = 0.0  # 1-sigma burn timing error, s
    max_impulse_arc_s: float = 60.0  # burns longer than this are split into several impulses
    seed: int = 0
    force_model: ForceModel = field(default_factory=ForceModel)
    record_interval_s: float = 1800.0  # decimated time series (a multiple of dt_c_s)
    u0_rad: float = 0.0  # initial mean argument of latitude on the reference

    def __post_init__(self) -> None:
        _check("days", self.days, 0.1, 3660.0, "days")
        _check("deadband_m", self.deadband_m, 0.0, 1.0e6, "m", lo_open=True)
        _check("dt_c_s", self.dt_c_s, 1.0, 3600.0, "s")
        _check("nav_warmup_s", self.nav_warmup_s, 0.0, 30 * 86400.0, "s")
        _check("magnitude_error_pct", self.magnitude_error_pct, 0.0, 50.0, "%")
        _check("pointing_error_deg", self.pointing_error_deg, 0.0, 45.0, "deg")
        _check("timing_error_s", self.timing_error_s, 0.0, 600.0, "s")
        _check("max_impulse_arc_s", self.max_impulse_arc_s, 1.0, 3600.0, "s")
        _check("u0_rad", self.u0_rad, -TWO_PI, TWO_PI, "rad")
        rec = _check("record_interval_s", self.record_interval_s, self.dt_c_s, 30 * 86400.0, "s")
        ratio = rec / self.dt_c_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise InputError(f"record_interval_s: {rec:g} s is not a multiple of dt_c_s = {self.dt_c_s:g} s")
        if not isinstance(self.seed, int | np.integer) or isinstance(self.seed, bool) or not 0 <= self.seed < 2**63:
            raise InputError(f"seed: {self.seed!r} is outside the allowed range 0..2^63-1 (an int)")
        for name, typ in (("gps", GpsSettings), ("force_model", ForceModel)):
            if not isinstance(getattr(self, name), typ):
                raise InputError(f"{name}: {getattr(self, name)!r} is not a {typ.__name__}")
        if self.navigator is not None and not isinstance(self.navigator, NavigatorSettings):
            raise InputError(f"navigator: {self.navigator!r} is not a NavigatorSettings or None")
        if self.navigation:
            if self.gps.sigma_pos_m <= 0.0:
                raise InputError(
                    f"gps.sigma_pos_m: {self.gps.sigma_pos_m:g} m with navigation on; allowed range (0, 1e4] m "
                    "(the Kalman navigator needs noisy fixes; use navigation=False for a noise-free loop)")
            if self.gps.interval_s > self.dt_c_s:
                raise InputError(f"gps.interval_s: {self.gps.interval_s:g} s exceeds dt_c_s = {self.dt_c_s:g} s; "
                                 f"allowed range [0.1, {self.dt_c_s:g}] s")
            self.navigator_settings()  # validates the matched tuning
        elif self.nav_every_fix:
            raise InputError("nav_every_fix: True is inconsistent with navigation=False (no navigator runs)")
        if self.nav_every_fix:
            m = self.dt_c_s / self.gps.interval_s
            if abs(m - round(m)) > 1e-9:
                raise InputError(f"gps.interval_s: {self.gps.interval_s:g} s must divide dt_c_s = "
                                 f"{self.dt_c_s:g} s when nav_every_fix is on")

    def navigator_settings(self) -> NavigatorSettings:
        """The given navigator, else one tuned to ``gps`` whose dynamics have the Sun and Moon when the truth
        does (without them the best process noise is 1e-8 m²/s³, analytics/navigator.py)."""
        if self.navigator is not None:
            return self.navigator
        if self.force_model.third_body:
            return NavigatorSettings.matching(self.gps)
        return NavigatorSettings.matching(self.gps, third_body=False, accel_psd=1e-8)

    def to_dict(self) -> dict[str, Any]:
        nav = self.navigator_settings().to_dict() if self.navigation else None
        return {
            "days": self.days, "deadband_m": self.deadband_m, "dt_c_s": self.dt_c_s, "gps": self.gps.to_dict(),
            "navigation": self.navigation, "navigator": nav, "nav_every_fix": self.nav_every_fix,
            "nav_warmup_s": self.nav_warmup_s, "magnitude_error_pct": self.magnitude_error_pct,
            "pointing_error_deg": self.pointing_error_deg, "timing_error_s": self.timing_error_s,
            "max_impulse_arc_s": self.max_impulse_arc_s, "seed": self.seed,
            "force_model": self.force_model.describe(), "record_interval_s": self.record_interval_s,
            "u0_rad": self.u0_rad,
        }


@dataclass(frozen=True)
class ExecutedManeuver:
    """One executed command (all its impulses)."""

    t_command_s: float
    t_exec_s: float  # actual time of the first impulse
    t_end_s: float  # actual time of the last impulse
    kind: str  # "tangential" or "two-burn"
    delta_a_cmd_m: float
    delta_ex_cmd: float
    delta_ey_cmd: float
    dv_cmd_mps: float  # sum of |commanded impulse|
    dv_exec_mps: float  # sum of |executed impulse|
    propellant_kg: float
    n_impulses: int
    realised_delta_a_m: float  # truth: mean a just after the last impulse - just before the first
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class SampleSeries:
    """Every Δt_C sample of the run (t = 0 .. days)."""

    t_s: np.ndarray
    true_drift_m: np.ndarray  # orbit-averaged truth D
    raw_true_drift_m: np.ndarray  # Eq 1 from the osculating truth elements
    est_drift_m: np.ndarray  # raw D the controller saw (from the estimate)
    est_sigma_m: np.ndarray  # its 1-sigma from the navigator covariance


@dataclass(frozen=True)
class RecordSeries:
    """Decimated record (every ``record_interval_s``)."""

    t_s: np.ndarray
    true_drift_m: np.ndarray
    est_drift_m: np.ndarray
    est_drift_avg_m: np.ndarray  # one-orbit mean of the raw estimated D
    smoothed_drift_m: np.ndarray  # the controller's own smoothed D (``smoothed_drift_m`` or
    # ``estimate.d_bar_m``) where it exposes one, else NaN
    mean_a_m: np.ndarray
    ex: np.ndarray
    ey: np.ndarray
    mass_kg: np.ndarray


@dataclass(frozen=True)
class SimulationResult:
    config: SimulationConfig
    controller_name: str
    samples: SampleSeries
    series: RecordSeries
    maneuvers: tuple[ExecutedManeuver, ...]
    summary: dict[str, Any]  # includes "provenance"
    provenance: dict[str, Any]
    out_of_plane: dict[str, Any] | None = None  # with ``node_burns``: the executed node burns, daily mean Ω and i

    def to_dict(self, include_samples: bool = False) -> dict[str, Any]:
        """JSON-ready: config, summary, maneuver log and the decimated series (NaN -> None)."""

        def arr(x: np.ndarray) -> list[float | None]:
            return [float(v) if math.isfinite(v) else None for v in np.asarray(x, dtype=float)]

        out: dict[str, Any] = {
            "controller": self.controller_name,
            "config": self.config.to_dict(),
            "summary": self.summary,
            "maneuvers": [m.to_dict() for m in self.maneuvers],
            "series": {name: arr(getattr(self.series, name)) for name in RecordSeries.__dataclass_fields__},
        }
        if include_samples:
            out["samples"] = {name: arr(getattr(self.samples, name)) for name in SampleSeries.__dataclass_fields__}
        return out


@dataclass
class _Impulse:
    t_s: float
    dv_rtn_mps: np.ndarray
    cmd_index: int
    last: bool  # the last impulse of its command
    sigma_rtn: np.ndarray | None = None  # navigator only: variances (R, T, N) of the impulse


@dataclass(frozen=True)
class NodeBurnCommand:
    """An out-of-plane burn the loop executes at a node (an LTDN band, ``analytics.ltdn_plan``): at the first
    pass of ``u_rad`` (0 ascending, π descending) of the *estimated* mean argument of latitude from
    ``t_s − half an orbit``, the ``dv_rtn_mps`` impulse (its finite burn's impulse equivalent). Commands with the
    same ``group`` go one after the other at successive passes (a plane change split over nodes)."""

    t_s: float
    u_rad: float
    dv_rtn_mps: tuple[float, float, float]
    group: int = 0


@dataclass
class _CommandLog:
    cmd: ManeuverCommand
    t_command_s: float
    kind: str
    dv_cmd_mps: float
    n_impulses: int
    t_first: float = math.nan
    t_last: float = math.nan
    dv_exec_mps: float = 0.0
    propellant_kg: float = 0.0
    done: bool = False


def _profile_offset_s(profile: SolarProfile, epoch: datetime) -> float:
    return (epoch - profile.start).total_seconds()


def _forecasts(controller: object, explicit: SolarProfile | None) -> list[tuple[str, SolarProfile]]:
    found: list[tuple[str, SolarProfile]] = []
    if explicit is not None:
        found.append(("forecast_profile", explicit))
    holders = [("controller", controller), ("controller.ddot", getattr(controller, "ddot", None))]
    for label, obj in holders:
        if obj is None:
            continue
        for attr in ("forecast", "forecast_profile", "profile"):
            p = getattr(obj, attr, None)
            if isinstance(p, SolarProfile):
                found.append((f"{label}.{attr}", p))
    return found


def _settings_dict(controller: object) -> dict[str, Any] | None:
    """The controller's settings (the law's variant: limits, windows, D-ddot mode...), JSON-ready."""
    settings = getattr(controller, "settings", None)
    if settings is None or not is_dataclass(settings) or isinstance(settings, type):
        return None
    return {k: v for k, v in asdict(settings).items() if isinstance(v, int | float | str | bool | None)}


def _controller_smoothed_drift(controller: object) -> float | None:
    """The controller's own smoothed D if it exposes one (``smoothed_drift_m`` or ``estimate.d_bar_m``)."""
    sm = getattr(controller, "smoothed_drift_m", None)
    if sm is None:
        sm = getattr(getattr(controller, "estimate", None), "d_bar_m", None)
    if isinstance(sm, int | float) and not isinstance(sm, bool) and math.isfinite(sm):
        return float(sm)
    return None


def _validate_inputs(config: SimulationConfig, controller: Controller, truth_profile: SolarProfile | None,
                     satellite: Satellite, ref: ReferenceOrbit, epoch: datetime,
                     forecast_profile: SolarProfile | None) -> None:
    if not isinstance(config, SimulationConfig):
        raise InputError(f"config: {config!r} is not a SimulationConfig")
    if not isinstance(satellite, Satellite):
        raise InputError(f"satellite: {satellite!r} is not a Satellite")
    if not isinstance(ref, ReferenceOrbit):
        raise InputError(f"ref: {ref!r} is not a ReferenceOrbit")
    if not isinstance(epoch, datetime) or epoch.tzinfo is None:
        raise InputError(f"epoch: {epoch!r} must be a timezone-aware UTC datetime")
    for meth in ("observe", "notify_executed"):
        if not callable(getattr(controller, meth, None)):
            raise InputError(f"controller: {type(controller).__name__} has no method {meth}() (planner.controller)")
    span = config.days * 86400.0
    if truth_profile is None:
        if config.force_model.drag in ("msis", "msis00"):
            raise InputError(f"truth_profile: None, but the truth drag model '{config.force_model.drag}' "
                             "needs a solar profile covering the run")
    else:
        if not isinstance(truth_profile, SolarProfile):
            raise InputError(f"truth_profile: {truth_profile!r} is not a SolarProfile")
        t0 = _profile_offset_s(truth_profile, epoch)
        try:
            truth_profile.require_cover(t0, t0 + span)
        except InputError as exc:
            raise InputError(f"truth_profile: {exc}") from exc
    for label, prof in _forecasts(controller, forecast_profile):
        t0 = _profile_offset_s(prof, epoch)
        try:
            prof.require_cover(t0, t0 + span)
        except InputError as exc:
            raise InputError(f"{label}: {exc}") from exc


def _versions() -> dict[str, str]:
    return package_versions("numpy", "scipy", "numba")


def _continuous_drift(track: ReferenceTrack, t: np.ndarray, raan: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Eq 1 along a series of unwrapped elements without the 2 pi wraps of ``drift_m`` (continuous even
    when an uncontrolled track drifts by more than half the equatorial spacing); equal to
    ``track.drift_m`` while |D| stays below it."""
    d_raan = raan - np.asarray(track.raan_ref(t))
    d_u = u - np.asarray(track.u_ref(t))
    d_raan -= TWO_PI * np.round(d_raan[0] / TWO_PI)
    d_u -= TWO_PI * np.round(d_u[0] / TWO_PI)
    return np.asarray(R_EARTH * (d_raan + d_u / track.ref.revs_per_day))


def _window_average(t: np.ndarray, x: np.ndarray, period: float, t_eval: np.ndarray) -> np.ndarray:
    """One-period running mean of x(t) at t_eval (inside [t0, t1]) by integrating a cubic spline;
    the window is shifted inside the series at its ends (one-sided there)."""
    if t[-1] - t[0] < period:
        raise InputError(f"averaging: series spans {t[-1] - t[0]:.0f} s, less than one period {period:.0f} s")
    anti = CubicSpline(t, x).antiderivative()
    lo = np.clip(t_eval - 0.5 * period, t[0], t[-1] - period)
    return np.asarray((anti(lo + period) - anti(lo)) / period)


def _segment_average(t: np.ndarray, x: np.ndarray, period: float,
                     intervals: Sequence[tuple[float, float]]) -> np.ndarray:
    """One-period running means computed separately between maneuvers, so a burn's jump is not smeared.

    ``intervals`` are (first, last) impulse times of each maneuver (increasing). A sample at an impulse
    time is after it. Samples inside a maneuver (between its first and last impulse, e.g. between the
    two burns of a pair) are linearly interpolated between the neighbouring segments; a segment shorter
    than one period keeps the unsplit running mean (its window crosses a burn)."""
    out = _window_average(t, x, period, t)
    if not intervals:
        return out
    firsts = np.array([a for a, _ in intervals])
    lasts = np.array([b for _, b in intervals])
    seg = np.searchsorted(firsts, t, side="right")
    inside = np.zeros(t.size, dtype=bool)
    has = seg > 0
    inside[has] = t[has] < lasts[seg[has] - 1]
    key = np.where(inside, -1, seg)
    edges = [0, *(np.flatnonzero(np.diff(key)) + 1).tolist(), t.size]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if key[a] >= 0 and t[b - 1] - t[a] >= period:
            out[a:b] = _window_average(t[a:b], x[a:b], period, t[a:b])
    if np.any(inside) and not np.all(inside):
        out[inside] = np.interp(t[inside], t[~inside], out[~inside])
    return out


class _Loop:
    """State of one run (kept in one object so the per-sample path stays short)."""

    def __init__(self, config: SimulationConfig, controller: Controller, truth: TruthPropagator,
                 satellite: Satellite, ref: ReferenceOrbit, y0: np.ndarray, track: ReferenceTrack) -> None:
        self.cfg = config
        self.ctl = controller
        self.sat = satellite
        self.ref = ref
        self.track = track
        self.stepper: Stepper = truth.stepper(y0)
        self.t_truth = 0.0
        ss = np.random.SeedSequence(config.seed).spawn(4)
        self.rng_noise, self.rng_bias, self.rng_exec, self.rng_init = (np.random.default_rng(s) for s in ss)
        self.gps = GpsReceiver(config.gps, self.rng_noise, self.rng_bias)
        self.nav = (Navigator(config.navigator_settings(), float(truth.params[F.P_JD0])) if config.navigation
                    else None)
        self.truth_pending: list[_Impulse] = []
        self.nav_pending: list[_Impulse] = []
        self.logs: list[_CommandLog] = []
        self.rejected = 0
        self.ignored = 0
        self.node_queue: list[NodeBurnCommand] = []  # out-of-plane node burns still to schedule, by time
        self.node_done: list[tuple[float, float, float, float]] = []  # (t, |ΔV|, kg, truth u at the burn)
        self.consts = np.array([MU_EARTH, R_EARTH, track.raan0_rad, ref.raan_dot, track.u0_rad, ref.u_dot,
                                ref.revs_per_day])
        self.zero6 = np.zeros((6, 6))

    # --- truth ------------------------------------------------------------------------------------
    def _exec_truth(self, imp: _Impulse) -> None:
        tb = max(imp.t_s, self.t_truth)
        self.stepper.advance_to(tb)
        self.t_truth = tb
        dm = self.stepper.apply_impulse(imp.dv_rtn_mps)
        if imp.cmd_index < 0:  # an out-of-plane node burn: not the controller's
            y = self.stepper.y
            h = np.cross(y[:3], y[3:6])
            node = np.array([-h[1], h[0], 0.0]) / math.hypot(h[0], h[1])
            u = math.atan2(float(y[:3] @ np.cross(h / np.linalg.norm(h), node)), float(y[:3] @ node))
            self.node_done.append((tb, float(np.linalg.norm(imp.dv_rtn_mps)), dm, u % TWO_PI))
            return
        log = self.logs[imp.cmd_index]
        if math.isnan(log.t_first):
            log.t_first = tb
        log.t_last = tb
        log.dv_exec_mps += float(np.linalg.norm(imp.dv_rtn_mps))
        log.propellant_kg += dm
        if imp.last:
            log.done = True
            self.ctl.notify_executed(log.cmd, tb)

    def block_steps(self, k: int, n: int, t_steps: np.ndarray) -> int:
        """How many control steps from step ``k`` on can be computed ahead (0: none, step by step): none while
        impulses are pending, and only those whose fixes the truth's dense output already covers
        (``Stepper.dense_until_s``: sampling there does not advance the integrator, so a burn commanded in
        the block can still be executed at its epoch). At most ``_BLOCK_STEPS``."""
        if self.truth_pending or self.nav_pending:
            return 0
        # the last fix of step j is at t_steps[j]
        m = min(n - k + 1, _BLOCK_STEPS, int(np.searchsorted(t_steps, self.stepper.dense_until_s, side="right")) - k)
        return m if m >= 2 else 0

    def truth_at(self, times: np.ndarray) -> np.ndarray:
        """Truth states at increasing times, executing due impulses (an impulse at t precedes a sample at t)."""
        pend = self.truth_pending
        if not pend or pend[0].t_s > times[-1]:
            out = self.stepper.states_at(times)
            self.t_truth = float(times[-1])
            return out
        out = np.empty((len(times), 6))
        j = 0
        while j < len(times):
            if pend and pend[0].t_s <= times[-1]:
                j1 = int(np.searchsorted(times, pend[0].t_s, side="left"))
            else:
                j1 = len(times)
            if j1 > j:
                out[j:j1] = self.stepper.states_at(times[j:j1])
                self.t_truth = float(times[j1 - 1])
                j = j1
            if j < len(times):
                self._exec_truth(pend.pop(0))
        return out

    # --- navigator ----------------------------------------------------------------------------------
    def _exec_nav(self, imp: _Impulse) -> None:
        nav = self.nav
        assert nav is not None
        nav.predict_to(max(imp.t_s, nav.t_s))
        basis = rtn_basis(nav.x[:3], nav.x[3:6])
        cov = basis.T @ np.diag(imp.sigma_rtn if imp.sigma_rtn is not None else np.zeros(3)) @ basis
        nav.apply_impulse(basis.T @ imp.dv_rtn_mps, cov)

    def nav_process(self, times: np.ndarray, z: np.ndarray) -> None:
        nav = self.nav
        assert nav is not None
        pend = self.nav_pending
        j = 0
        while j < len(times):
            if pend and pend[0].t_s <= times[-1]:
                j1 = int(np.searchsorted(times, pend[0].t_s, side="left"))
            else:
                j1 = len(times)
            if j1 > j:
                nav.process(times[j:j1], z[j:j1])
                j = j1
            if j < len(times):
                self._exec_nav(pend.pop(0))

    # --- maneuver application -----------------------------------------------------------------------
    def _burn_impulses(self, dv_mps: float, t_center: float | None, t_start: float, cmd_index: int,
                       last_burn: bool) -> tuple[list[_Impulse], list[_Impulse]]:
        """Truth and navigator impulses of one tangential burn of signed ``dv_mps``."""
        cfg = self.cfg
        w = self.rng_exec.standard_normal(4)  # always 4 draws per burn: streams stay aligned
        mag = abs(dv_mps) * (1.0 + cfg.magnitude_error_pct / 100.0 * w[0])
        th_r = math.radians(cfg.pointing_error_deg) * w[1]
        th_n = math.radians(cfg.pointing_error_deg) * w[2]
        direction = np.array([th_r, math.copysign(1.0, dv_mps), th_n])
        direction /= np.linalg.norm(direction)
        dur = burn_duration_s(self.stepper.mass_kg, abs(dv_mps), self.sat)
        n = max(1, math.ceil(dur / cfg.max_impulse_arc_s))
        if t_center is None:  # "now": the arc starts at t_start, a timing error only delays it
            first = t_start + abs(cfg.timing_error_s * w[3]) + 0.5 * dur / n
            nominal_first = t_start + 0.5 * dur / n
        else:
            first = t_center + cfg.timing_error_s * w[3] - 0.5 * dur + 0.5 * dur / n
            nominal_first = t_center - 0.5 * dur + 0.5 * dur / n
        s_mag = max(cfg.magnitude_error_pct, _MIN_EXEC_SIGMA_PCT) / 100.0 * abs(dv_mps) / n
        s_pt = math.radians(max(cfg.pointing_error_deg, _MIN_EXEC_SIGMA_DEG)) * abs(dv_mps) / n
        sig = np.array([s_pt**2, s_mag**2, s_pt**2])
        truth, nav = [], []
        for j in range(n):
            truth.append(_Impulse(first + j * dur / n, mag / n * direction, cmd_index, last_burn and j == n - 1))
            nav.append(_Impulse(nominal_first + j * dur / n, np.array([0.0, dv_mps / n, 0.0]), cmd_index,
                                last_burn and j == n - 1, sig))
        return truth, nav

    def _next_pass(self, t_from: float, u_now: float, t_now: float, u_target: float, margin: float) -> float:
        """First time >= t_from + margin at which the (estimated) mean argument of latitude is u_target."""
        udot = self.ref.u_dot
        u_from = u_now + udot * (t_from - t_now)
        t = t_from + ((u_target - u_from) % TWO_PI) / udot
        while t < t_from + margin:
            t += TWO_PI / udot
        return t

    def schedule_nodes(self, t: float, u_est: float) -> None:
        """The next group of node burns, when due, at the estimated passes of their nodes (truth and navigator)."""
        q = self.node_queue
        half = 0.5 * TWO_PI / self.ref.u_dot
        if not q or t < q[0].t_s - half or self.truth_pending or self.nav_pending:
            return
        grp = q[0].group
        tr, nv = [], []
        t_from = t
        while q and q[0].group == grp:
            c = q.pop(0)
            tc = self._next_pass(t_from, u_est, t, c.u_rad, 4.0 * self.cfg.timing_error_s + 1.0)
            dv = np.asarray(c.dv_rtn_mps, dtype=float)
            tr.append(_Impulse(tc, dv, -1, False))
            sig = (max(self.cfg.magnitude_error_pct, _MIN_EXEC_SIGMA_PCT) / 100.0 * float(np.linalg.norm(dv))) ** 2
            nv.append(_Impulse(tc, dv.copy(), -1, False, np.full(3, sig)))
            t_from = tc + 1.0
        self.truth_pending = tr
        if self.nav is not None:
            self.nav_pending = nv

    def schedule(self, cmd: ManeuverCommand, t: float, est: np.ndarray, u_est: float) -> None:
        if self.truth_pending or self.nav_pending:
            self.rejected += 1
            return
        v = float(np.linalg.norm(est[3:6]))
        idx = len(self.logs)
        if cmd.delta_ex == 0.0 and cmd.delta_ey == 0.0:
            if cmd.delta_a_m == 0.0:
                self.ignored += 1
                return
            dv = single_tangential(cmd.delta_a_m, self.ref.a_m, v)
            self.logs.append(_CommandLog(cmd, t, "tangential", abs(dv), 0))
            tr, nv = self._burn_impulses(dv, None, t, idx, True)
        else:
            pair = two_burn(cmd.delta_a_m, cmd.delta_ex, cmd.delta_ey, self.ref.a_m, v)
            burns = [(d, u) for d, u in ((pair.dv1_mps, pair.u1_rad), (pair.dv2_mps, pair.u2_rad)) if d != 0.0]
            if not burns:
                self.ignored += 1
                return
            self.logs.append(_CommandLog(cmd, t, "two-burn", pair.total_dv_mps, 0))
            tr, nv = [], []
            t_from = t
            margin = 4.0 * self.cfg.timing_error_s + 1.0
            for k, (d, u) in enumerate(burns):
                half = 0.5 * burn_duration_s(self.stepper.mass_kg, abs(d), self.sat)
                tc = self._next_pass(t_from, u_est, t, u, margin + half)
                a, b = self._burn_impulses(d, tc, t, idx, k == len(burns) - 1)
                tr += a
                nv += b
                t_from = tc + half
        self.logs[idx].n_impulses = len(tr)
        self.truth_pending = sorted(tr, key=lambda i: i.t_s)
        if self.nav is not None:
            self.nav_pending = sorted(nv, key=lambda i: i.t_s)


def simulate(config: SimulationConfig, controller: Controller, truth_profile: SolarProfile | None,
             satellite: Satellite, ref: ReferenceOrbit, epoch: datetime,
             progress: ProgressCallback | None = None, *,
             forecast_profile: SolarProfile | None = None,
             initial: tuple[np.ndarray, ReferenceTrack] | None = None,
             node_burns: Sequence[NodeBurnCommand] | None = None) -> SimulationResult:
    """Run Galski & Orlando's Figure 1 loop for ``config.days`` from ``epoch``; see the module docstring.

    ``truth_profile`` drives the truth atmosphere (may be None for the exponential / no-drag models).
    ``forecast_profile`` (and any SolarProfile the controller, or its ``ddot`` model, holds as
    ``forecast``, ``forecast_profile`` or ``profile``) is checked to cover the run.
    ``progress(fraction)`` is called about once a simulated day. All validation happens before the
    first propagation step. ``initial = (y0, track)``: start from that osculating EME2000 state, D measured
    on that reference track (default: on the reference at ``config.u0_rad``, D = 0). ``node_burns``: out-of-plane
    burns the loop executes at the estimated node passes (``NodeBurnCommand``; an LTDN band); the result's
    ``out_of_plane`` then lists them with the daily orbit-averaged Ω and i of the truth (also for an empty list).
    """
    _validate_inputs(config, controller, truth_profile, satellite, ref, epoch, forecast_profile)
    wall0 = time.perf_counter()
    truth = default_truth(satellite, epoch, truth_profile, ref, config.force_model)
    if initial is None:
        ini = initial_state_on_reference(ref, epoch, u0_rad=config.u0_rad)
        y0, track = ini.y0, ini.track
    else:  # the caller's osculating state and the reference track its D is measured against
        y0, track = np.asarray(initial[0], dtype=float), initial[1]
    loop = _Loop(config, controller, truth, satellite, ref, y0, track)
    loop.node_queue = sorted(node_burns or (), key=lambda c: c.t_s)

    dt = float(config.dt_c_s)
    n = int(round(config.days * 86400.0 / dt))
    period = TWO_PI / ref.u_dot
    n_ext = int(math.ceil(0.5 * period / dt)) + 2
    n_tot = n + n_ext
    t_all = np.arange(n_tot + 1) * dt
    truth_y = np.empty((n_tot + 1, 6))
    est_y = np.empty((n + 1, 6))
    est_d = np.empty(n + 1)
    est_sig = np.empty(n + 1)
    rec_every = int(round(config.record_interval_s / dt))
    rec_idx = np.arange(0, n + 1, rec_every)
    rec_smoothed = np.full(rec_idx.size, np.nan)
    rec_mass = np.empty(rec_idx.size)
    gps_err2 = 0.0
    n_fix = 0
    nav = loop.nav
    sub = int(round(dt / config.gps.interval_s)) if config.nav_every_fix else 1
    sub_offsets = (np.arange(1, sub + 1) - sub) * (dt / sub)  # fix times in (t - dt, t]
    warmup = config.nav_warmup_s if config.navigation else 0.0
    progress_every = max(1, int(round(86400.0 / dt)))
    ctl_name = str(getattr(controller, "name", type(controller).__name__))
    r = 0

    def after_step(k: int, t: float, est: np.ndarray, d: float, sig: float, a: float, ex: float, ey: float,
                   u: float) -> None:
        nonlocal r
        est_d[k] = d
        est_sig[k] = sig
        if t >= warmup:
            cmd = controller.observe(Observation(t, d, sig, a, ex, ey, u))
            if cmd is not None:
                loop.schedule(cmd, t, est.copy(), u)
        if loop.node_queue:
            loop.schedule_nodes(t, u)
        if r < rec_idx.size and rec_idx[r] == k:
            sm = _controller_smoothed_drift(controller)
            if sm is not None:
                rec_smoothed[r] = float(sm)
            rec_mass[r] = loop.stepper.mass_kg
            r += 1
        if progress is not None and k % progress_every == 0:
            progress(k / n if n else 1.0)

    observe_block = getattr(controller, "observe_block", None)

    def after_steps(k0: int, t_steps: np.ndarray, obs: np.ndarray) -> int:
        """``after_step`` of the steps k0, k0 + 1, ... of a block with the controller's ``observe_block`` (the
        same observations, commands, records and progress calls in the same order; the controller's smoothed D
        per step from the call); returns the index of the step the block ends at (a command left impulses
        pending) or the last."""
        nonlocal r
        assert observe_block is not None
        m = len(t_steps)
        est_d[k0:k0 + m] = obs[:, 0]
        est_sig[k0:k0 + m] = obs[:, 1]
        before = _controller_smoothed_drift(controller)
        smoothed = np.full(m, math.nan if before is None else before)
        i = int(np.searchsorted(t_steps, warmup, side="left"))  # the first step at t >= warmup
        end = m - 1
        while i < m:
            sm_i = smoothed[i:]
            res = observe_block(t_steps[i:], obs[i:], sm_i)
            if res is None:
                break
            j = i + int(res[0])
            loop.schedule(res[1], float(t_steps[j]), est_y[k0 + j].copy(), float(obs[j, 5]))
            if loop.truth_pending or loop.nav_pending:
                end = j
                break
            i = j + 1
        mass = loop.stepper.mass_kg
        while r < rec_idx.size and rec_idx[r] <= k0 + end:
            sm = float(smoothed[rec_idx[r] - k0])
            if math.isfinite(sm):
                rec_smoothed[r] = sm
            rec_mass[r] = mass
            r += 1
        if progress is not None:
            for kk in range(k0 + (-k0) % progress_every, k0 + end + 1, progress_every):
                progress(kk / n if n else 1.0)
        return end

    k = 0
    while k <= n:
        t = k * dt
        m_blk = loop.block_steps(k, n, t_all) if nav is not None and k > 0 else 0
        if m_blk and nav is not None:
            # steps computed ahead in one go (truth from the dense output already integrated, GPS, navigator and
            # observations compiled): the same numbers as step by step. A command that leaves impulses pending
            # ends the block there; the navigator goes back to its state after that step.
            n_upd = nav.n_updates
            t_steps = t_all[k:k + m_blk]
            times = t_steps if sub == 1 else (t_steps[:, None] + sub_offsets[None, :]).ravel()
            states = loop.stepper.states_at(times)
            z, _ = loop.gps.positions(times, states, consume=False)
            err2 = np.sum(((z - states[:, :3]) ** 2).reshape(m_blk, -1), axis=1)
            xs, ps, obs = nav.process_steps(times, z, sub, t_steps, loop.consts)
            t_l = t_steps.tolist()
            # the block's truth, estimates, fix count and error sums are stored up to the step it ends at (the
            # controller sees none of them before; the GPS noise is consumed at the end, nothing draws it meanwhile)
            truth_y[k:k + m_blk] = states[sub - 1::sub]
            est_y[k:k + m_blk] = xs[:, :6]
            i_end = m_blk - 1
            if observe_block is not None:  # the controller takes the block in one call
                i_end = after_steps(k, t_steps, obs)
                loop.t_truth = t_l[i_end]
                if i_end < m_blk - 1:
                    nav.restore(t_l[i_end], xs[i_end], ps[i_end], n_upd + (i_end + 1) * sub)
            else:
                obs_l = obs.tolist()
                for i in range(m_blk):
                    kk = k + i
                    tk = t_l[i]
                    loop.t_truth = tk
                    after_step(kk, tk, est_y[kk], *obs_l[i])
                    if loop.truth_pending or loop.nav_pending:
                        if i < m_blk - 1:
                            nav.restore(tk, xs[i], ps[i], n_upd + (i + 1) * sub)
                        i_end = i
                        break
            loop.gps.consume(sub * (i_end + 1))
            for e2 in err2[:i_end + 1].tolist():  # summed in step order, as step by step
                gps_err2 += e2
            n_fix += sub * (i_end + 1)
            k = k + i_end + 1
            continue
        if nav is None:
            y = loop.truth_at(t_all[k:k + 1])[0]
            est = y
            cov = loop.zero6
        else:
            times = t_all[k:k + 1] if (sub == 1 or k == 0) else t + sub_offsets
            states = loop.truth_at(times)
            y = states[-1]
            z, _ = loop.gps.positions(times, states)
            gps_err2 += float(np.sum((z - states[:, :3]) ** 2))
            n_fix += len(times)
            if k == 0:
                v_fix = states[0, 3:] + config.gps.sigma_vel_mps * loop.rng_init.standard_normal(3)
                nav.initialise(0.0, z[0], v_fix)
            else:
                loop.nav_process(times, z)
            est = nav.x[:6]
            cov = nav.P[:6, :6]
        truth_y[k] = y
        est_y[k] = est
        d, sig, a, ex, ey, u = _observe(np.ascontiguousarray(est), np.ascontiguousarray(cov), t, loop.consts)
        after_step(k, t, est, d, sig, a, ex, ey, u)
        k += 1
    # half an orbit past the end, for centred averaging windows (no control); impulses due after the end are not
    # executed
    loop.truth_pending.clear()
    loop.nav_pending.clear()
    if n_tot > n:
        truth_y[n + 1:] = loop.truth_at(t_all[n + 1:])
    if progress is not None:
        progress(1.0)

    # ---- evaluation from the truth ---------------------------------------------------------------
    el = nonsingular_arrays(truth_y)
    raw_true = _continuous_drift(track, t_all, el["raan"], el["u"])
    true_d_all = _window_average(t_all, raw_true, period, t_all)
    intervals = sorted([*((log.t_first, log.t_last) for log in loop.logs if not math.isnan(log.t_first)),
                        *((b[0], b[0]) for b in loop.node_done)])
    mean = {key: _segment_average(t_all, el[key], period, intervals) for key in ("a", "ex", "ey")}
    ts = t_all[: n + 1]
    true_d = true_d_all[: n + 1]
    est_avg = _window_average(ts, est_d, period, ts) if ts[-1] - ts[0] >= period else est_d.copy()

    maneuvers = []
    for log in loop.logs:
        if not log.done:
            continue
        i0 = max(int(np.searchsorted(t_all, log.t_first, side="left")) - 1, 0)  # last sample before
        i1 = min(int(np.searchsorted(t_all, log.t_last, side="left")), n_tot)  # first sample after
        maneuvers.append(ExecutedManeuver(
            t_command_s=float(log.t_command_s), t_exec_s=float(log.t_first), t_end_s=float(log.t_last),
            kind=log.kind, delta_a_cmd_m=float(log.cmd.delta_a_m), delta_ex_cmd=float(log.cmd.delta_ex),
            delta_ey_cmd=float(log.cmd.delta_ey), dv_cmd_mps=float(log.dv_cmd_mps),
            dv_exec_mps=float(log.dv_exec_mps), propellant_kg=float(log.propellant_kg),
            n_impulses=log.n_impulses, realised_delta_a_m=float(mean["a"][i1] - mean["a"][i0]),
            reason=str(log.cmd.reason)))
    unexecuted = sum(1 for log in loop.logs if not log.done)

    settled = ts >= min(0.5 * 86400.0, 0.5 * ts[-1])
    raw_wrapped = track.drift_m(ts, el["raan"][: n + 1], el["u"][: n + 1])  # as the controller's D
    nav_err = np.linalg.norm(est_y[:, :3] - truth_y[: n + 1, :3], axis=1)
    das = [m.delta_a_cmd_m for m in maneuvers]
    outside = np.abs(true_d) > config.deadband_m
    wall = time.perf_counter() - wall0
    provenance: dict[str, Any] = {
        "seed": config.seed,
        "force_model": config.force_model.describe(),
        "truth_profile": truth_profile.provenance() if truth_profile is not None else None,
        "forecast_profile": ("the truth profile (perfect forecast)" if forecast_profile is None
                             or forecast_profile is truth_profile else forecast_profile.provenance()),
        "density": dict(truth.density.provenance),
        "satellite": satellite.name,
        "satellite_parameters": {k: v for k, v in asdict(satellite).items() if k != "calibration"},
        "satellite_calibration": satellite.calibration,
        "reference": ref.to_dict(),
        "epoch": epoch.isoformat(),
        "controller": ctl_name,
        "controller_settings": _settings_dict(controller),
        "config": config.to_dict(),
        "versions": _versions(),
        "evaluation": "true D = one-orbit running mean of Eq 1 on the truth states (cubic-spline integral, "
                      f"{dt:g} s samples); band |D| <= {config.deadband_m:g} m",
    }
    summary: dict[str, Any] = {
        "maneuver_count": len(maneuvers),
        "total_delta_a_m": float(sum(das)),
        "max_delta_a_m": float(max(das)) if das else None,
        "min_delta_a_m": float(min(das)) if das else None,
        "total_dv_mps": float(sum(m.dv_exec_mps for m in maneuvers)),
        "propellant_kg": float(sum(m.propellant_kg for m in maneuvers)),
        "max_drift_m": float(true_d.max()),
        "min_drift_m": float(true_d.min()),
        "time_outside_band_s": float(np.count_nonzero(outside) * dt),
        "wall_s": wall,
        "rejected_commands": loop.rejected,
        "ignored_commands": loop.ignored,
        "unexecuted_commands": unexecuted,
        "final_mass_kg": float(loop.stepper.mass_kg),
        "truth_steps": int(loop.stepper.n_steps),
        "nav_position_rms_m": float(np.sqrt(np.mean(nav_err[settled] ** 2))) if nav is not None else 0.0,
        "gps_position_rms_m": math.sqrt(gps_err2 / n_fix) if n_fix else 0.0,
        "est_drift_rms_error_m": float(np.sqrt(np.mean((est_d - raw_wrapped)[settled] ** 2))),
        "provenance": provenance,
    }
    oop = None
    if node_burns is not None:
        day = max(1, int(round(86400.0 / dt)))
        seg = {key: orbit_average(t_all, el[key], period)[: n + 1:day] for key in ("raan", "i")}  # as the verifier
        summary["out_of_plane_burns"] = len(loop.node_done)
        summary["out_of_plane_dv_mps"] = float(sum(b[1] for b in loop.node_done))
        summary["out_of_plane_propellant_kg"] = float(sum(b[2] for b in loop.node_done))
        oop = {"burns": [{"t_s": b[0], "dv_mps": b[1], "propellant_kg": b[2], "truth_u_rad": b[3]}
                         for b in loop.node_done],
               "unexecuted": len(loop.node_queue), "t_s": ts[::day], "raan_avg_rad": seg["raan"],
               "i_avg_rad": seg["i"]}
    return SimulationResult(
        config=config,
        controller_name=ctl_name,
        samples=SampleSeries(ts, true_d, raw_true[: n + 1], est_d, est_sig),
        series=RecordSeries(
            t_s=ts[rec_idx], true_drift_m=true_d[rec_idx], est_drift_m=est_d[rec_idx],
            est_drift_avg_m=est_avg[rec_idx], smoothed_drift_m=rec_smoothed,
            mean_a_m=mean["a"][rec_idx], ex=mean["ex"][rec_idx], ey=mean["ey"][rec_idx], mass_kg=rec_mass),
        maneuvers=tuple(maneuvers),
        summary=summary,
        provenance=provenance,
        out_of_plane=oop,
    )
