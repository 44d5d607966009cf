"""Assembling closed-loop scenarios: the paper's settings, controllers by law name, and one run.

Shared by the command line, the service and the benchmarks so all three run the same thing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np

from analytics.closed_loop import SimulationConfig, SimulationResult, simulate
from models import satellite as satellite_mod
from models.drift import ReferenceTrack
from models.errors import InputError
from models.propagator import ForceModel
from models.reference import ReferenceOrbit, reference_preset
from models.satellite import Satellite
from models.solar_inputs import solar_profile_from_spec
from models.spaceweather import SolarProfile
from models.truth import default_truth, mean_element_model
from planner.controller import Controller
from planner.ddot import DdotModel, PhysicsDdot, PolynomialDdot, SumDdot, TabulatedDdot, load_cbers_table
from planner.galski import ConstantAmplitudeController, GalskiController, GalskiSettings, ripple_matched_window_s
from planner.kuga_control import KugaController

LAWS = ("galski", "constant", "kuga", "nlp-mpc")
DDOT_SOURCES = ("physics", "polynomial")
DEFAULT_EPOCH = datetime(2001, 1, 1, tzinfo=UTC)

# Galski & Orlando section 3: smoothing windows (D, D-dot) in hours per case
PAPER_SMOOTHING_H = {
    ("moderate", 3900.0): (3.0, 6.0),
    ("moderate", 100.0): (8.0, 20.0),
    ("critical", 3900.0): (8.0, 40.0),
    ("critical", 100.0): (8.0, 25.0),
}


def paper_smoothing_h(profile: str, deadband_m: float) -> tuple[float, float]:
    """The paper's windows for its four cases; otherwise those of the nearest dead-band."""
    key = (profile, float(deadband_m))
    if key in PAPER_SMOOTHING_H:
        return PAPER_SMOOTHING_H[key]
    return (3.0, 6.0) if deadband_m >= 1000.0 else (8.0, 20.0)


@dataclass(frozen=True)
class Scenario:
    law: str = "galski"
    profile: str | SolarProfile = "moderate"  # the one profile syntax (load_profile), or a profile
    forecast: str | SolarProfile | None = None  # None: the controller's forecast is the truth profile
    deadband_m: float = 3900.0  # control limits +-deadband_m (Galski's D_max = -D_min)
    requirement_m: float | None = None  # evaluation band for time outside (default: +-deadband_m)
    control_margin_m: float = 0.0  # the law's control limits are +-(deadband_m - control_margin_m)
    mission_end_known: bool = False  # nlp-mpc plans no further than the end of the run (``MpcSettings.mission_end_s``)
    days: float = 365.0
    seed: int = 1
    step_m: float = 3.0  # constant-amplitude law
    smoothing_d_h: float | None = None
    smoothing_ddot_h: float | None = None
    ddot: str = "physics"
    ddot_mode: str = "instant"  # Galski Eq 12 with D-ddot now (the paper) or over the coming arc
    match_ripple: bool = True  # windows moved to whole orbits so the J2 ripple of raw D cancels
    lag_compensation: bool = False  # smoothed D and D-dot moved to the current time (not in the paper)
    navigation: bool = True
    nav_every_fix: bool = False  # the navigator processes every 9 s GPS fix (else one per 180 s)
    satellite: Satellite | str = satellite_mod.DEFAULT_PRESET  # a Satellite or a preset name
    reference: ReferenceOrbit | str = satellite_mod.DEFAULT_PRESET  # a ReferenceOrbit or a preset name
    epoch: datetime | None = None  # None: the truth profile's first day (a CelesTrak year's 1 January)
    initial: tuple[np.ndarray, ReferenceTrack] | None = None  # (osculating state, track); None: on the reference
    magnitude_error_pct: float = 0.0
    # nlp-mpc is told the 1-σ magnitude error: arcs after a burn keep a reserve above D_min of
    # RESERVE_PER_SIGMA x σ of the band width (an overburn by a fraction s deepens the next minimum by ≈ 4 s W)
    execution_reserve: bool = False
    xi: float = 0.0
    epsilon_m: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise InputError(f"law: '{self.law}' is not one of {', '.join(LAWS)}")
        if self.ddot not in DDOT_SOURCES:
            raise InputError(f"ddot: '{self.ddot}' is not one of {', '.join(DDOT_SOURCES)}")
        if not (math.isfinite(self.deadband_m) and 1.0 <= self.deadband_m <= 100e3):
            raise InputError(f"deadband_m: {self.deadband_m} is outside 1..100000 m")
        if not (math.isfinite(self.days) and 0 < self.days <= 3660):
            raise InputError(f"days: {self.days} is outside (0, 3660]")
        if not (math.isfinite(self.control_margin_m) and 0.0 <= self.control_margin_m < 0.5 * self.deadband_m):
            raise InputError(f"control_margin_m: {self.control_margin_m} is outside [0, {0.5 * self.deadband_m:g}) m "
                             "(half the dead-band)")
        if not (math.isfinite(self.step_m) and 0 < self.step_m <= 1000):
            raise InputError(f"step_m: {self.step_m} is outside (0, 1000] m")

    @property
    def profile_name(self) -> str:
        return self.profile.name if isinstance(self.profile, SolarProfile) else self.profile

    @property
    def sat(self) -> Satellite:
        return satellite_mod.preset(self.satellite) if isinstance(self.satellite, str) else self.satellite

    @property
    def ref(self) -> ReferenceOrbit:
        return reference_preset(self.reference) if isinstance(self.reference, str) else self.reference

    def windows_s(self, orbit_period_s: float, dt_c_s: float = 180.0) -> tuple[float, float]:
        """Smoothing windows for D and D-dot: the paper's (or the user's), by default moved to the
        nearest whole number of orbits. Raw D from osculating elements carries a ~180 m ripple at once
        and twice the orbital frequency; the paper's 3 h / 6 h windows (3.6 orbits) pass enough of it
        to bias the smoothed D-dot by up to ~80 m/day, i.e. ~1.5 km of overshoot at +-3.9 km."""
        # the constant-amplitude law's windows are not published (ref [1]): 3 h / 6 h
        d_h, dd_h = (3.0, 6.0) if self.law == "constant" else paper_smoothing_h(self.profile_name, self.deadband_m)
        windows = ((self.smoothing_d_h or d_h) * 3600.0, (self.smoothing_ddot_h or dd_h) * 3600.0)
        if not self.match_ripple:
            return windows
        d_s, dd_s = (ripple_matched_window_s(w, orbit_period_s, dt_c_s, harmonic=1) for w in windows)
        return d_s, dd_s


def load_profile(name: str | SolarProfile, epoch: datetime | None, days: float) -> SolarProfile:
    """A profile in the one syntax of every command (``models.solar_inputs.solar_profile_from_spec``: a preset, a
    CelesTrak year ``2003`` or range, a file, ``a+b`` splices, ``@shift=N`` / ``@scale=k`` modifiers) covering
    ``days`` (+3 days of margin) from ``epoch``; with ``epoch=None`` the profile's own first day (a year's
    1 January, a preset's 2001-01-01). A SolarProfile is returned as it is (the simulator checks its coverage)."""
    if isinstance(name, SolarProfile):
        return name
    return solar_profile_from_spec(name, epoch=epoch, days=days + 3.0)


def ddot_model(kind: str, forecast: SolarProfile, sat: satellite_mod.Satellite, ref: ReferenceOrbit,
               epoch: datetime, days: float) -> DdotModel:
    """The controller's D-ddot from its *forecast* profile, tabulated hourly over the span: the mean-element
    model's drag and luni-solar terms (``physics``), or the polynomial table's drag D-ddot plus the luni-solar
    terms of the drag-free mean-element model (``polynomial``)."""
    if kind == "polynomial":
        table = load_cbers_table()
        preset = satellite_mod.preset(table.satellite)
        if (sat.drag_area_m2, sat.cd, sat.mass_kg) != (preset.drag_area_m2, preset.cd, preset.mass_kg) or \
                abs(ref.a_m - reference_preset(table.satellite).a_m) > 1.0:
            raise InputError(f"ddot: 'polynomial' is the D-ddot table fitted for the '{table.satellite}' preset "
                             "(satellite and reference orbit); this case differs: use ddot 'physics', or fit a table "
                             "with python -m planner.ddot")
        mp, ini = mean_element_model(default_truth(sat, epoch, None, ref, ForceModel(drag="none")), ref)
        model: DdotModel = SumDdot(PolynomialDdot(table, forecast, epoch),
                                   PhysicsDdot(mp, ref, np.array(ini.mean.as_array()), luni_solar=True))
    else:
        mp, ini = mean_element_model(default_truth(sat, epoch, forecast, ref), ref)
        model = PhysicsDdot(mp, ref, np.array(ini.mean.as_array()), luni_solar=True)
    return TabulatedDdot(model, 0.0, days * 86400.0 + 86400.0)


# the symmetric arc across the band W after a burn whose Ḋ jump is off by a fraction s reaches its minimum
# ≈ 4 s W deeper (apex depth Ḋ+²/2D'' with Ḋ+ ≈ √(2 D'' W)); 8σ of W is 2σ of that. Why 2σ: a reserve of kσ
# of the depth leaves the arcs (1 − 4kσ) W, so the count grows by 1/√(1 − 4kσ), and the share P(z > k) of arcs
# that still go deeper needs a lowering correction (one more burn each): at σ = 2 % the expected count
# 1/√(1 − 0.08k) (1 + P(z > k)) is 1.208 / 1.137 / 1.116 / 1.125 × at k = 1 / 1.5 / 2 / 2.5. Measured (rehearsal,
# 2 % errors, seed 1): moderate ±3900 m reserve 2.5/8/12/16 % of W -> 13/13/12/12 burns; moderate ±100 m 12 % ->
# 74 burns, 0.533 days outside, 16 % -> 71 burns, 0 days outside
RESERVE_PER_SIGMA = 8.0
MAX_RESERVE_FRACTION = 0.2  # of the band width (MpcSettings.hysteresis_fraction's bound)


def build_controller(sc: Scenario, ref: ReferenceOrbit, ddot: DdotModel,
                     limits_m: tuple[float, float] | None = None) -> Controller:
    """The controller of ``sc.law``. Its control limits are ``±(sc.deadband_m − sc.control_margin_m)`` unless
    ``limits_m = (D_min, D_max)`` is given (an asymmetric band, or a band shifted into the frame of a
    track that starts at D = 0; the constant-amplitude law uses D_max only)."""
    d_s, dd_s = sc.windows_s(2 * math.pi / ref.u_dot)
    half = sc.deadband_m - sc.control_margin_m
    d_min, d_max = (-half, half) if limits_m is None else (float(limits_m[0]), float(limits_m[1]))
    if sc.law == "galski":
        return GalskiController(GalskiSettings(d_max_m=d_max, d_min_m=d_min, smoothing_d_s=d_s,
                                               smoothing_ddot_s=dd_s, ddot_mode=sc.ddot_mode,
                                               lag_compensation=sc.lag_compensation), ref, ddot)
    if sc.law == "constant":
        # ref [1] of the paper maneuvered up to once per orbit (666 a year): no 24 h lockout; commands
        # resume once the D window has refilled after the smoothing restart
        return ConstantAmplitudeController(sc.step_m, d_max, d_s, dd_s, ref, ddot,
                                           lag_compensation=sc.lag_compensation)
    if sc.law == "kuga":
        return KugaController(ref, ddot, d_min, d_max, d_s, dd_s, xi=sc.xi, epsilon_m=sc.epsilon_m)
    from planner.mpc import MpcSettings, NlpMpcController
    from planner.prediction import drift_gain_from_mean_model

    horizon_s = min(90.0, max(sc.days, 2.0)) * 86400.0
    src = getattr(ddot, "source", ddot)  # the physics D-ddot's mean-element model also gives the prior dDdot/da
    gain = (drift_gain_from_mean_model(src.mean_propagator, ref, src.x_ref) if isinstance(src, PhysicsDdot)
            else None)
    reserve = MpcSettings.hysteresis_fraction
    if sc.execution_reserve:
        reserve = max(reserve, min(RESERVE_PER_SIGMA * sc.magnitude_error_pct / 100.0, MAX_RESERVE_FRACTION))
    settings = MpcSettings(d_min_m=d_min, d_max_m=d_max, horizon_s=horizon_s, gain_per_s=gain,
                           mission_end_s=sc.days * 86400.0 if sc.mission_end_known else None,
                           hysteresis_fraction=reserve)
    return NlpMpcController(settings, ref, ddot)


def scenario_inputs(sc: Scenario) -> tuple[Satellite, ReferenceOrbit, datetime, SolarProfile, SolarProfile]:
    """The satellite, reference, epoch, truth profile and controller forecast of a scenario, resolved once."""
    sat, ref = sc.sat, sc.ref
    truth_profile = load_profile(sc.profile, sc.epoch, sc.days)
    epoch = sc.epoch or truth_profile.start
    forecast = load_profile(sc.forecast, epoch, sc.days) if sc.forecast else truth_profile
    return sat, ref, epoch, truth_profile, forecast


def run_scenario(sc: Scenario, progress: Callable[[float], None] | None = None) -> SimulationResult:
    sat, ref, epoch, truth_profile, forecast = scenario_inputs(sc)
    ddot = ddot_model(sc.ddot, forecast, sat, ref, epoch, sc.days)
    controller = build_controller(sc, ref, ddot)
    cfg = SimulationConfig(days=sc.days, deadband_m=sc.requirement_m or sc.deadband_m, navigation=sc.navigation,
                           nav_every_fix=sc.nav_every_fix and sc.navigation, seed=sc.seed,
                           magnitude_error_pct=sc.magnitude_error_pct)
    return simulate(cfg, controller, truth_profile, sat, ref, epoch, progress, forecast_profile=forecast,
                    initial=sc.initial)
