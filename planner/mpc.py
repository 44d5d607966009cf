"""Receding-horizon control: the NLP planner (``planner.nlp``) re-solved from the navigation estimate at
each decision time, executing only the first burn (``--law nlp-mpc``).

Estimation (the controller's own, not the simulator's). At a decision time the raw Galski D of the
observations since the last burn (at most ``fit_window_s``; with ``fit_across_burns`` also those before it,
each burn's Ḋ jump then a parameter with a prior) is fitted by weighted least squares (weights 1/σ²,
σ = ``drift_sigma_m``) with

    D_obs(t) − E(t, t_now) = D̂ + Ḋ̂ x + ĉ x²/2 + Σ_{n=1,2} (α_n cos n u + β_n sin n u),   x = t − t_now

where ``E`` is the forecast's double integral of D̈ (``planner.prediction.excess``), ĉ the forecast's
D̈ offset over the window (optional, off by default: see below) and the harmonics of the argument of
latitude absorb the J2 short-period ripple of the osculating D (hundreds of metres at 2u). The mean
eccentricity vector is the line-plus-harmonics fit of e_x, e_y since the last burn. The 1-σ of D̂ and Ḋ̂
from the fit's covariance feed the robust margins (``Margins.sigma_d_m``, ``sigma_d_dot_mps``) when ``robust`` is on.

Decisions: every ``replan_interval_s`` (6 h) once ``min_fit_s`` of post-burn data exist and the
lock-out after the last burn (24 h, Galski & Orlando) has passed — every ``coast_replan_s`` (1 day) while
the next planned burn is more than 2 days away; the plan covers ``horizon_s`` (90 days) with the D̈
forecast sampled on a ``ddot_step_s`` grid aligned to the simulation epoch (samples are cached). A decision
whose re-plan could not change the command or the next decision time keeps the last plan instead of solving
(event-triggered re-planning, ``_kept_plan``: the plan's first burn, moved by what the estimate changed since, stays
a guard clear of the next decision). If the plan's first burn falls before the next decision time it is
scheduled, and the command is issued at the first observation at or after its epoch less ``command_lead_s``
(None: 3/4 orbit for two-burn commands, so
that the Ḋ jump, centred between the pair, comes at the planned epoch on average; the default 0 lets it
come 3/4 orbit late on average, which leaves the arc ~10 m above its planned bottom at ±100 m. Measured
over a closed-loop year (moderate ±100 m, seed 1, 9 s fixes, with the D̈ offset fit and the 5 % hysteresis
of then): with the lead (and a 3000 s latency) the bottoms came at the plan's (+0.6 ± 8.9 m) but 12
corrective burns made it 79 burns, against 69 with 1 correction without it). Arcs after a planned burn keep
their lowest point a reserve of ``hysteresis_fraction`` of the band width above D_min
(``Margins.lower_reserve_m``) that the current arc does not need (hysteresis: a small error of an executed
burn is absorbed, not corrected by another burn; the tops are not lowered by it). The top of the
band is lowered by the drift during ``execution_latency_s`` (0.75-1.25 orbit without the lead, ±1/2 orbit
with it), since the track keeps rising until the burn is complete, at the rise rate of a full arc at the
largest D̈ of the next ``top_ddot_window_s`` (3 days; with the whole 90-day horizon's maximum the mean truth
D at the end of an arc was 86.0 m at critical ±100 m, with 3 days 89.8 m, the maximum 98.9 m).

The fit can also estimate an offset of the D̈ forecast over its window (Bayesian, prior 1-σ
``ddot_offset_sigma`` of max |D̈|; 0, the default, leaves the column out), which then corrects the planning
forecast, decaying into it with ``ddot_offset_tau_s``. It was the default while the closed loop's forecast
was the drag-only D̈: that is off by up to 10 % against the truth (the half-month lunar term), which biases
the Ḋ of a 2-day fit by 3-4 m/day. The complete physics D̈ (``planner.ddot.PhysicsDdot`` with
``luni_solar``) is within ~3 % per arc, better than one 2-day fit pins the offset (~±5 m/day², about 10 %),
so fitting it now adds noise: measured over closed-loop years (seed 1, 9 s fixes, moderate ±100 m) the
planned-vs-truth error of the arc bottoms scatters by 6.3 m (std) without the offset against 9.5 m with
σ = 0.1 and 8.8 m with σ = 0.03, and 66 burns against 69 and 68.

Mission end (``mission_end_s``, off by default). A receding horizon owes, at its end, the Δa of the drift
rate it leaves (``PlanOptions.terminal='drift_rate'``), so the last burn of a finite run still buys a full
arc. Once the rest of the mission needs at most one burn (the window greedy's count to the end), the plan
stops at the end with a free terminal state: that burn only keeps D inside the band until the end, the
cheapest such burn often coming before the top (the track then ends the run rising fast). The band is held
``mission_end_slack_s`` past the end with no burn in that time; by default the time the track takes to rise by
the hysteresis reserve at the top's rise rate, so the final arc ends that reserve below the top. Once the
current arc holds the whole band until the end without a burn the slack is dropped (as the bottom's reserve,
it is for arcs after a planned burn), so the noise of the last days does not call for one more small burn.
Earlier burns are planned as without the end: with the free terminal over several burns they moved earlier
(cheaper in Δa) and left the last arc at its longest, which cost one more burn at critical ±100 m.

dḊ/dΔa is learnt from the controller's own burns: once a full lock-out of post-burn data exists, the
burn's Ḋ jump is fitted without its prior from the data before and after it (``_fit(jump_prior=False)``);
the gain is the least squares through the origin of the jumps against Δa, with the prior (``gain_per_s``,
default Galski Eq 13) as one pseudo-burn of ``gain_prior_weight_m``.

The bias of the D̈ forecast is learnt the same way (``learn_ddot_ratio``, :meth:`NlpMpcController._learn_ratio`):
along an arc, the change of the fitted Ḋ̂ between decisions at least ``ratio_min_interval_s`` apart against the
forecast's ∫D̈ over the same time gives a sample of the ratio ρ of the observed to the forecast D̈; ρ is their
weighted least squares with exponential forgetting (``ratio_tau_s``, 10 days) and a prior ρ = 1 (1-σ
``ratio_prior_sigma``). The planning forecast is the forecast times ρ, and the fit removes ρ times the forecast's
double integral (computed from the one least-squares solve: the fit is linear in it, ``_Fit.scaled``). A forecast
F10.7 20 % low or high (a scale error) is a constant ρ (≈ 1.25 or 0.8 on the drag D̈ at moderate activity); a
9-day phase error of the 27-day oscillation a ρ the forgetting follows with a lag of days.

Size (~910 lines, ~75 of them this docstring): one controller, ``NlpMpcController``, whose estimation
(the fit), decisions, mission-end handling and gain learning share its state (the observation buffer, the burns
executed and pending, the learnt gain); ``MpcSettings`` documents each of its parameters. Split, the parts would
pass that state back and forth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from models.drift import drift_rate_change_per_delta_a
from models.errors import InputError
from models.reference import ReferenceOrbit
from planner.bounds import count_lower_bound
from planner.controller import ManeuverCommand, Observation
from planner.greedy import greedy_plan
from planner.nlp import PlanOptions, SolverCache, solve_problem
from planner.plan import Maneuver, Plan, PlanStatus
from planner.prediction import (
    ControlProblem,
    DdotProfile,
    DriftState,
    Margins,
    NumpyOps,
    PredictionModel,
    excess,
)

__all__ = ["MpcDecision", "MpcSettings", "NlpMpcController"]

FloatArray = npt.NDArray[np.float64]
DAY = 86400.0  # s


@dataclass(frozen=True)
class MpcSettings:
    """Receding-horizon settings (SI)."""

    d_min_m: float
    d_max_m: float
    horizon_s: float = 90 * DAY
    replan_interval_s: float = 6 * 3600.0
    lockout_s: float = DAY
    min_spacing_s: float = DAY
    fit_window_s: float = 2 * DAY  # observations fitted (with fit_across_burns, each burn's Ḋ jump a parameter)
    min_fit_s: float = 6 * 3600.0
    ddot_step_s: float = 6 * 3600.0
    robust: bool = True
    n_sigma: float = 3.0
    xi: float = 0.0  # relative error of the D̈ forecast (robust envelope)
    epsilon_m: float = 0.0  # execution error of Δa (robust envelope)
    max_dv_per_burn_mps: float | None = None
    e_tolerance: float | None = None
    n_starts: int = 1
    max_delta_a_m: float = 1000.0
    gain_per_s: float | None = None  # prior dḊ/dΔa (1/s); None: Galski Eq 13 for the reference
    learn_gain: bool = True  # re-estimate dḊ/dΔa from the Ḋ jump of every executed burn
    gain_prior_weight_m: float = 30.0  # the prior counts as one burn of this size in the gain estimate
    execution_latency_s: float = 6000.0  # how late the Ḋ jump can come after the planned epoch (see below)
    command_lead_s: float | None = 0.0  # two-burn commands go out this early; None: 3/4 of an orbit
    coast_replan_s: float = DAY  # re-plan interval while the next planned burn is > 2 days away
    hysteresis_fraction: float = 0.025  # reserve above D_min (fraction of the band width) of arcs after burns
    ddot_offset_sigma: float = 0.0  # prior 1-σ of the D̈ forecast error, fraction of max |D̈| (0: not fitted)
    ddot_offset_tau_s: float = 3 * DAY  # the fitted D̈ offset decays into the forecast with this time constant
    jump_prior_sigma: float = 0.03  # prior 1-σ of a burn's Ḋ jump about gain × Δa, fraction of it
    fit_across_burns: bool = False  # fit the data before the last burn too (its Ḋ jump a parameter)
    plan_with_ddot_offset: bool = True  # correct the planning forecast by the fitted D̈ offset
    top_ddot_window_s: float = 3 * DAY  # the top of the band is lowered by the rise at the max D̈ of this window
    mission_end_s: float | None = None  # the mission ends here: its last burn is sized for it (see below)
    mission_end_slack_s: float | None = None  # ... keep D in the band this long after it (None: see below)
    keep_coasting_plans: bool = True  # event-triggered re-planning while coasting (NlpMpcController._kept_plan)
    keep_min_lead_s: float = 5 * DAY  # ... only while the plan's first burn is at least this far
    keep_max_age_s: float = 7 * DAY  # ... and the plan at most this old
    keep_tolerance_fraction: float = 0.01  # ... and the estimate within this fraction of the band of its prediction
    keep_near_burns: bool = True  # event-triggered re-planning before a burn too (NlpMpcController._kept_plan)
    keep_guard_s: float = 3 * 3600.0  # ... a kept plan's first burn, moved by the estimate's change, this far clear
    learn_ddot_ratio: bool = True  # learn the ratio of the observed to the forecast D̈ (NlpMpcController._learn_ratio)
    ratio_tau_s: float = 20 * DAY  # ... its memory (exponential forgetting of the samples)
    bias_period_s: float | None = 27 * DAY  # ... and an error harmonic of this period (solar rotation); None: none
    harmonic_prior_sigma: float = 0.15  # ... prior 1-σ of its cos/sin amplitudes, fraction of the first forecast's mean
    ratio_prior_sigma: float = 0.3  # ... prior 1-σ of the ratio about 1
    ratio_min_interval_s: float = 0.5 * DAY  # ... a sample spans at least this long of one arc
    ratio_model_sigma: float = 0.02  # ... relative 1-σ of a sample beyond the fits' (in-arc model error)
    ratio_bounds: tuple[float, float] = (0.33, 3.0)  # ... clipped to this range
    ratio_huber: float = 3.0  # ... samples further off than this many σ are down-weighted (Huber)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.d_min_m) and math.isfinite(self.d_max_m) and self.d_min_m < self.d_max_m):
            raise InputError(f"settings.(d_min_m, d_max_m) = ({self.d_min_m!r}, {self.d_max_m!r}) m is outside the "
                             "allowed range: finite, d_min_m < d_max_m")
        checks = (("horizon_s", self.horizon_s, 2 * DAY, 3660 * DAY), ("replan_interval_s", self.replan_interval_s,
                  60.0, 30 * DAY), ("lockout_s", self.lockout_s, 0.0, 30 * DAY),
                  ("min_spacing_s", self.min_spacing_s, 0.0, 30 * DAY), ("fit_window_s", self.fit_window_s, 3600.0,
                  30 * DAY), ("min_fit_s", self.min_fit_s, 600.0, 30 * DAY),
                  ("ddot_step_s", self.ddot_step_s, 600.0, 5 * DAY), ("n_sigma", self.n_sigma, 0.0, 10.0),
                  ("xi", self.xi, 0.0, 0.9), ("epsilon_m", self.epsilon_m, 0.0, 1000.0),
                  ("max_delta_a_m", self.max_delta_a_m, 1.0, 1e4), ("gain_prior_weight_m",
                  self.gain_prior_weight_m, 1e-3, 1e4), ("execution_latency_s", self.execution_latency_s, 0.0,
                  DAY), ("coast_replan_s", self.coast_replan_s, 60.0, 30 * DAY),
                  ("hysteresis_fraction", self.hysteresis_fraction, 0.0, 0.2),
                  ("ddot_offset_sigma", self.ddot_offset_sigma, 0.0, 1.0),
                  ("ddot_offset_tau_s", self.ddot_offset_tau_s, 3600.0, 365 * DAY),
                  ("jump_prior_sigma", self.jump_prior_sigma, 1e-4, 1.0),
                  ("top_ddot_window_s", self.top_ddot_window_s, 0.0, 3660 * DAY),
                  ("keep_min_lead_s", self.keep_min_lead_s, 3 * DAY, 3660 * DAY),
                  ("keep_max_age_s", self.keep_max_age_s, 0.0, 3660 * DAY),
                  ("keep_tolerance_fraction", self.keep_tolerance_fraction, 0.0, 0.1),
                  ("keep_guard_s", self.keep_guard_s, 0.0, 30 * DAY),
                  ("ratio_tau_s", self.ratio_tau_s, 3600.0, 3660 * DAY),
                  ("ratio_prior_sigma", self.ratio_prior_sigma, 1e-3, 10.0),
                  ("ratio_min_interval_s", self.ratio_min_interval_s, 600.0, 30 * DAY),
                  ("ratio_model_sigma", self.ratio_model_sigma, 0.0, 1.0),
                  ("ratio_huber", self.ratio_huber, 0.5, 100.0),
                  ("harmonic_prior_sigma", self.harmonic_prior_sigma, 1e-3, 10.0))
        for name, value, lo, hi in checks:
            if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
                raise InputError(f"settings.{name} = {value!r} is outside the allowed range [{lo:g}, {hi:g}]")
        for name, lo, hi in (("command_lead_s", 0.0, DAY), ("mission_end_slack_s", 0.0, 30 * DAY),
                             ("bias_period_s", 2 * DAY, 3660 * DAY),
                             ("mission_end_s", 1.0, 3660 * DAY)):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v)
                                                              and lo <= v <= hi)):
                raise InputError(f"settings.{name} = {v!r} s is outside the allowed range [{lo:g}, {hi:g}] s (or None)")
        g = self.gain_per_s
        lo_r, hi_r = self.ratio_bounds
        if not (math.isfinite(lo_r) and math.isfinite(hi_r) and 0.0 < lo_r <= 1.0 <= hi_r <= 100.0):
            raise InputError(f"settings.ratio_bounds = {self.ratio_bounds!r} is outside the allowed range: "
                             "0 < low <= 1 <= high <= 100")
        for name in ("robust", "learn_gain", "fit_across_burns", "plan_with_ddot_offset", "keep_coasting_plans",
                     "learn_ddot_ratio", "keep_near_burns"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"settings.{name} = {getattr(self, name)!r} is not a bool")
        if g is not None and not (isinstance(g, int | float) and math.isfinite(g) and -1e-3 <= g < 0.0):
            raise InputError(f"settings.gain_per_s = {g!r} 1/s is outside the allowed range [-1e-3, 0) 1/s")


@dataclass(frozen=True)
class MpcDecision:
    """One re-plan: what the controller knew and decided (diagnostics)."""

    t_s: float
    d_hat_m: float
    d_dot_hat_mps: float
    sigma_d_m: float
    sigma_d_dot_mps: float
    status: str
    count: int
    count_lower_bound: int | None  # of the decisions that command a burn (None for the others: not computed)
    first_burn_s: float | None
    first_delta_a_m: float | None
    solve_s: float
    gain_per_s: float = math.nan
    ddot_offset_mps2: float = 0.0
    first_arc_min_m: float = math.nan  # the plan's lowest D on the arc after its first burn (model)
    ddot_ratio: float = 1.0  # the learnt ratio of the observed to the forecast D̈ the plan used


HARMONIC_CHI2 = 9.21  # the learnt bias harmonic is used once its amplitude is significant: χ² of 2 dof at 1 %
MAX_SIGMA_D_M = 1e5  # m, Margins.sigma_d_m's range
MAX_SIGMA_D_DOT_MPS = 0.1  # m/s, Margins.sigma_d_dot_mps's range


@dataclass
class _Burn:
    t_jump_s: float  # effective time of the Ḋ jump (the middle of a two-burn pair)
    t_first_s: float  # execution span (observations inside it are not fitted)
    t_last_s: float
    delta_a_m: float
    learnt: bool = False


@dataclass(frozen=True)
class _Fit:
    d_m: float
    d_dot_mps: float
    sigma_d_m: float
    sigma_d_dot_mps: float
    ex: float
    ey: float
    ddot_offset_mps2: float
    last_jump_mps: float  # fitted Ḋ jump of the last executed burn (nan when it is not in the fit)
    # the change of (D̂, Ḋ̂, last jump) per unit of the forecast's scale in the fit (the data minus ρ E: the fit is
    # linear, so the fit with the forecast times ρ is this one plus (ρ − 1) times these)
    # per component θ of the forecast's bias model (NlpMpcController._bias_ddot: the forecast times θ0, the cos and
    # sin of the error harmonic times θ1, θ2)
    d_per_bias_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    d_dot_per_bias_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    jump_per_bias_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def corrected(self, theta: FloatArray) -> _Fit:
        """The fit against the forecast plus its learnt bias θ (its double integral removed from the data too)."""
        if not np.any(theta):
            return self
        th = [float(v) for v in theta]

        def dot(sens: tuple[float, float, float]) -> float:
            return sum(a * b for a, b in zip(th, sens, strict=True))

        return replace(self, d_m=self.d_m + dot(self.d_per_bias_m),
                       d_dot_mps=self.d_dot_mps + dot(self.d_dot_per_bias_mps),
                       last_jump_mps=self.last_jump_mps + dot(self.jump_per_bias_mps))


def _three(v: Any) -> tuple[float, float, float]:
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,))
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass
class _Pending:
    t_s: float
    delta_a_m: float
    delta_ex: float
    delta_ey: float
    reason: str


DdotSource = Callable[[Any], Any] | Any


class NlpMpcController:
    """``planner.controller.Controller`` running the NLP planner in a receding horizon."""

    name = "nlp-mpc"

    def __init__(self, settings: MpcSettings, ref: ReferenceOrbit, ddot: DdotSource | DdotProfile,
                 options: PlanOptions | None = None) -> None:
        self.settings = settings
        self.ref = ref
        self._ddot_src = ddot
        self._samples: dict[int, float] = {}
        # the observations of the fit window as rows (t, D, σ_D, e_x, e_y, u) of a growing array, rows [_n0, _n1)
        self._ob = np.empty((4096, 6))
        self._n0 = 0
        self._n1 = 0
        self._last_burn_t = -math.inf
        self._next_decision_t = -math.inf
        self._pending: _Pending | None = None
        self._cache = SolverCache()
        self._steady: tuple[float, float] | None = None
        self.decisions: list[MpcDecision] = []
        self.executed: list[ManeuverCommand] = []
        # dḊ/dΔa: least squares through the origin of the measured Ḋ jumps, the prior as one pseudo-burn
        g0 = settings.gain_per_s if settings.gain_per_s is not None else drift_rate_change_per_delta_a(ref)
        self.gain_prior_per_s = g0
        self._gain_num = g0 * settings.gain_prior_weight_m ** 2
        self._gain_den = settings.gain_prior_weight_m ** 2
        self.gain_samples: list[tuple[float, float, float]] = []  # (t_burn, Δa, measured jump / Δa)
        self._burns: list[_Burn] = []  # executed burns still inside the fit window
        # the bias of the D̈ forecast (_learn_ratio): normal equations with forgetting, the prior kept apart
        self._bias_m = np.zeros((3, 3))
        self._bias_v = np.zeros(3)
        self._ratio_t = -math.inf
        self._c_ref = 0.0  # m/s², the D̈ scale of the harmonic (the first forecast's mean |D̈|)
        self._ratio_anchor: tuple[float, float, FloatArray, float, float] | None = None  # t, Ḋ̂, dḊ̂/dθ, σ_Ḋ, burn
        self.ratio_samples: list[tuple[float, float, float]] = []  # (t, ΔḊ observed / ΔḊ forecast, weight)
        self.last_plan: Plan | None = None  # the last solved plan and its problem
        self.last_problem: ControlProblem | None = None
        self._solved: tuple[float, float, float, FloatArray] | None = None  # (t, gain, last burn, bias θ), last solve
        self._options = options or PlanOptions(n_starts=settings.n_starts, time_limit_s=5.0,
                                               min_spacing_s=settings.min_spacing_s, first_burn_late_weight=1.0,
                                               terminal="drift_rate", max_iter=300, mu_strategy="monotone")

    @property
    def command_lead_s(self) -> float:
        """How early a two-burn command is issued: the pair's Ḋ jump is centred between its burns, a quarter
        orbit after the first, which comes at the next pass of its argument of latitude (0-1 orbit after the
        command): 3/4 of an orbit on average, then ±1/2 orbit (``execution_latency_s``)."""
        lead = self.settings.command_lead_s
        return 0.75 * 2.0 * math.pi / self.ref.u_dot if lead is None else lead

    # ---- forecast --------------------------------------------------------------------------------
    def _ddot_value(self, t_s: float) -> float:
        src = self._ddot_src
        if isinstance(src, DdotProfile):
            return float(src.ddot(t_s))
        fn = getattr(src, "ddot_mps2", src)
        return float(fn(t_s))

    def _profile(self, t_now: float, t_end: float | None = None, prune: bool = True) -> DdotProfile:
        h = self.settings.ddot_step_s
        j0 = int(math.floor(t_now / h))
        j1 = int(math.ceil((t_now + self.settings.horizon_s if t_end is None else t_end) / h))
        idx = range(j0, j1 + 1)
        vals = []
        for j in idx:
            v = self._samples.get(j)
            if v is None:
                v = self._ddot_value(j * h)
                self._samples[j] = v
            vals.append(v)
        keep = j0 - 2 - int(math.ceil(self.settings.fit_window_s / h))  # the fit looks back one window
        for j in [k for k in self._samples if prune and k < keep]:
            del self._samples[j]
        return DdotProfile(np.array([j * h for j in idx], dtype=float), np.array(vals), source="mpc forecast")

    # ---- estimation -------------------------------------------------------------------------------
    def _fit(self, t_now: float, jump_prior: bool = True) -> _Fit:
        """Weighted least squares over the observations of the last ``fit_window_s``, across burns:

            D_obs − E(t, t_now) = D̂ + Ḋ̂ x + ĉ x²/2 + Σ_n (α_n cos n u + β_n sin n u) + Σ_k J_k max(x_k − x, 0)

        (x = t − t_now; E the forecast's double integral of D̈; ĉ the forecast's D̈ offset, prior
        N(0, (``ddot_offset_sigma`` max |D̈|)²); J_k the Ḋ jump of burn k, prior N(γ Δa_k, (``jump_prior_sigma``
        γ Δa_k)²) unless ``jump_prior`` is off). Observations inside a burn's execution are left out."""
        st = self.settings
        t0 = t_now - st.fit_window_s
        if not st.fit_across_burns and self._burns:
            if jump_prior:  # the data since the last burn
                t0 = max(t0, self._burns[-1].t_last_s)
            elif len(self._burns) > 1:  # gain learning: both sides of the last burn, back to the one before
                t0 = max(t0, self._burns[-2].t_last_s)
        buf = self._ob[self._n0:self._n1]
        sel = buf[:, 0] >= t0
        for b in self._burns:  # observations inside a burn's execution are left out
            sel &= ~((buf[:, 0] >= b.t_first_s - 300.0) & (buf[:, 0] <= b.t_last_s + 300.0))
        obs = buf[sel]
        t, d, u = obs[:, 0], obs[:, 1], obs[:, 5]
        sig = np.maximum(obs[:, 2], 1e-3)
        fit_prof = self._profile(min(t0, float(t[0])), t_now, prune=False)
        e_curv = np.asarray(excess(NumpyOps(fit_prof), t_now, t))
        x = (t - t_now) / DAY
        burns = [b for b in self._burns if b.t_jump_s > float(t[0])]
        # σ_c = 0 (or no curvature in the forecast): no offset column at all
        sig_c = st.ddot_offset_sigma * float(np.max(np.abs(fit_prof.ddot_mps2))) * DAY * DAY
        n_c = 1 if sig_c > 0.0 else 0
        cols = [np.ones_like(t), x, *([0.5 * x * x] if n_c else []), np.cos(u), np.sin(u), np.cos(2 * u),
                np.sin(2 * u)]
        cols += [np.maximum((b.t_jump_s - t_now) / DAY - x, 0.0) for b in burns]
        a = np.column_stack(cols)
        w = 1.0 / sig
        rows, ys = [a * w[:, None]], [(d - e_curv) * w]
        n_col = a.shape[1]
        j_col = 6 + n_c  # the first jump column
        # priors as pseudo-observations (units: m/day², m/day)
        if n_c:
            rows.append(np.eye(1, n_col, 2) / sig_c)
            ys.append(np.zeros(1))
        if jump_prior:
            for k, b in enumerate(burns):
                j0 = self.gain_per_s * b.delta_a_m * DAY
                sj = max(st.jump_prior_sigma * abs(j0), 1e-3)
                rows.append(np.eye(1, n_col, j_col + k) / sj)
                ys.append(np.array([j0 / sj]))
        aw, y = np.vstack(rows), np.concatenate(ys)
        # more right-hand sides: minus the double integrals of the bias model's components (the forecast, the cos and
        # sin of the error harmonic): the coefficients' change per unit of each (the fit is linear in them)
        pad = np.zeros(y.size - e_curv.size)
        rhs = [y] + [np.concatenate([-e_k * w, pad]) for e_k in (e_curv, *self._harmonic_excess(t_now, t))]
        sol_all, *_ = np.linalg.lstsq(aw, np.column_stack(rhs), rcond=None)
        coef, sens = sol_all[:, 0], sol_all[:, 1:]
        resid = y - aw @ coef
        chi2 = float(resid @ resid) / max(1, len(y) - n_col)
        cov = np.linalg.pinv(aw.T @ aw) * max(chi2, 1.0)
        # the mean eccentricity vector jumps at burns: fitted on the observations since the last one
        post = t > (self._burns[-1].t_last_s + 300.0 if self._burns else -math.inf)
        if np.count_nonzero(post) < 10:
            post = np.ones_like(t, dtype=bool)
        ae = a[post][:, [0, 1, *range(2 + n_c, 6 + n_c)]]
        exy, *_ = np.linalg.lstsq(ae, obs[post][:, 3:5], rcond=None)
        ex_c, ey_c = exy[:, 0], exy[:, 1]
        last_in_fit = bool(burns) and burns[-1] is self._burns[-1]  # ``burns`` is a suffix of ``_burns``
        # e rotates slowly (period ~ 120 d): the intercept of a linear fit is the mean e at t_now
        j_last = j_col + len(burns) - 1
        return _Fit(float(coef[0]), float(coef[1]) / DAY, math.sqrt(max(cov[0, 0], 0.0)),
                    math.sqrt(max(cov[1, 1], 0.0)) / DAY, float(ex_c[0]), float(ey_c[0]),
                    float(coef[2]) / DAY**2 if n_c else 0.0,
                    float(coef[j_last]) / DAY if last_in_fit else math.nan,
                    _three(sens[0]), _three(sens[1] / DAY), _three(sens[j_last] / DAY if last_in_fit else 0.0))

    def _harmonic_excess(self, t_now: float, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Double integrals from t_now of c_ref cos(ω t) and c_ref sin(ω t) (m; ω = 2π/``bias_period_s``, c_ref the
        bias model's D̈ scale); zeros without the harmonic."""
        per = self.settings.bias_period_s
        if per is None or not self.settings.learn_ddot_ratio:
            z = np.zeros_like(t)
            return z, z
        om = 2.0 * math.pi / per
        c0, s0 = math.cos(om * t_now), math.sin(om * t_now)
        dt = t - t_now
        k = self._c_ref / om
        e_cos = k * ((c0 - np.cos(om * t)) / om - s0 * dt)
        e_sin = k * ((s0 - np.sin(om * t)) / om + c0 * dt)
        return e_cos, e_sin

    def _corrected(self, profile: DdotProfile, t_now: float, offset: float) -> DdotProfile:
        """The forecast plus the fitted offset, decaying with ``ddot_offset_tau_s`` after t_now."""
        if offset == 0.0:
            return profile
        t = profile.t_s
        decay = np.exp(-np.maximum(t - t_now, 0.0) / self.settings.ddot_offset_tau_s)
        return DdotProfile(t, profile.ddot_mps2 + offset * decay, source=profile.source + " + fitted offset")

    # ---- Controller protocol ---------------------------------------------------------------------
    @property
    def bias_theta(self) -> FloatArray:
        """The learnt bias of the forecast: θ0 = ratio − 1 and the harmonic's cos/sin amplitudes θ1, θ2 (fractions
        of the first forecast's mean |D̈|); zeros without learning."""
        st = self.settings
        if not st.learn_ddot_ratio:
            return np.zeros(3)
        big = 1e12  # no harmonic: its amplitudes pinned at 0 ...
        learnt = st.bias_period_s is not None
        h = 1.0 / st.harmonic_prior_sigma ** 2 if learnt else big
        a = self._bias_m + np.diag([1.0 / st.ratio_prior_sigma ** 2, h, h])
        th = np.linalg.solve(a, self._bias_v)
        if learnt:  # ... used only where the data tell it from none: its amplitude's χ² (2 dof) against its
            # posterior covariance past HARMONIC_CHI2. Over the first days the cos/sin columns are nearly collinear
            # with the ratio and their least squares traded a ratio of 1.17 against the harmonic (moderate ±3900 m,
            # day 9 of a perfect forecast: the first burn 7 % too large, a lowering burn a week later); a harmonic
            # fitted to the scatter of a perfect forecast's samples also cost burns at ±100 m
            amp = th[1:]
            if float(amp @ np.linalg.solve(np.linalg.inv(a)[1:, 1:], amp)) < HARMONIC_CHI2:
                th = np.linalg.solve(self._bias_m + np.diag([1.0 / st.ratio_prior_sigma ** 2, big, big]),
                                     self._bias_v)
        th[0] = min(max(1.0 + th[0], st.ratio_bounds[0]), st.ratio_bounds[1]) - 1.0
        return np.clip(th, [-math.inf, -2.0, -2.0], [math.inf, 2.0, 2.0])

    @property
    def ddot_ratio(self) -> float:
        """Current estimate of the ratio of the observed to the forecast D̈ (1 without learning)."""
        return 1.0 + float(self.bias_theta[0])

    def _bias_ddot(self, t_s: FloatArray, ddot_mps2: FloatArray, theta: FloatArray) -> FloatArray:
        """The forecast corrected by the bias θ: D̈ (1 + θ0) + c_ref (θ1 cos ω t + θ2 sin ω t), kept above a fifth
        of the scaled forecast where that is positive (the harmonic never turns a drag D̈ negative)."""
        scaled = ddot_mps2 * (1.0 + theta[0])
        out = scaled
        per = self.settings.bias_period_s
        if per is not None and (theta[1] or theta[2]):
            om = 2.0 * math.pi / per
            out = scaled + self._c_ref * (theta[1] * np.cos(om * t_s) + theta[2] * np.sin(om * t_s))
            out = np.maximum(out, np.minimum(scaled, 0.2 * scaled))
        return np.asarray(out, dtype=float)

    @property
    def gain_per_s(self) -> float:
        """Current estimate of dḊ/dΔa (1/s)."""
        return self._gain_num / self._gain_den

    def notify_executed(self, cmd: ManeuverCommand, t_s: float) -> None:
        if not math.isfinite(t_s):
            raise InputError(f"t_s = {t_s!r} s is not finite; a finite time is required")
        # a two-burn pair (Δe commanded) ends half an orbit after it began; its Ḋ jump is centred between
        half_orbit = math.pi / self.ref.u_dot if (cmd.delta_ex != 0.0 or cmd.delta_ey != 0.0) else 0.0
        self._burns.append(_Burn(t_s - 0.5 * half_orbit, t_s - half_orbit, t_s, cmd.delta_a_m))
        self.executed.append(cmd)
        self._last_burn_t = t_s
        self._pending = None
        self._next_decision_t = t_s + max(self.settings.lockout_s, self.settings.min_fit_s)

    def observe(self, obs: Observation) -> ManeuverCommand | None:
        t = obs.t_s
        if not (math.isfinite(t) and math.isfinite(obs.drift_m)):
            raise InputError(f"observation: t_s = {t!r}, drift_m = {obs.drift_m!r} must be finite")
        if self._n1 == self._ob.shape[0]:  # full: move the window's rows to the front, grow if still full
            n = self._n1 - self._n0
            if n > self._ob.shape[0] // 2:
                grown = np.empty((2 * self._ob.shape[0], 6))
                grown[:n] = self._ob[self._n0:self._n1]
                self._ob = grown
            else:
                self._ob[:n] = self._ob[self._n0:self._n1]
            self._n0, self._n1 = 0, n
        self._ob[self._n1] = (t, obs.drift_m, obs.drift_sigma_m, obs.ex, obs.ey, obs.u_rad)
        self._n1 += 1
        keep = t - self.settings.fit_window_s
        if self._ob[self._n0, 0] < keep - 3600.0:
            # observations come in increasing time: drop the leading ones older than the window
            self._n0 += int(np.searchsorted(self._ob[self._n0:self._n1, 0], keep, side="left"))
            self._burns = [b for b in self._burns if b.t_last_s >= keep]
        if self._pending is not None and t >= self._pending.t_s:
            p = self._pending
            self._pending = None
            return ManeuverCommand(t, p.delta_a_m, p.delta_ex, p.delta_ey, p.reason)
        span = t - max(self._ob[self._n0, 0], self._last_burn_t)
        if t < self._next_decision_t or span < self.settings.min_fit_s:
            return None
        if t < self._last_burn_t + self.settings.lockout_s:
            return None
        end = self.settings.mission_end_s
        if end is not None and t > end - 3600.0:
            return None  # too late in the mission for a burn to matter
        self._decide(t)
        if self._pending is not None and t >= self._pending.t_s:
            p = self._pending
            self._pending = None
            return ManeuverCommand(t, p.delta_a_m, p.delta_ex, p.delta_ey, p.reason)
        return None

    def observe_block(self, t_s: FloatArray, obs: FloatArray,
                      smoothed_out: FloatArray | None = None) -> tuple[int, ManeuverCommand] | None:
        """``observe`` of ``obs[i] = (drift_m, drift_sigma_m, a_m, ex, ey, u_rad)`` at ``t_s[i]`` in order, up to the
        first that returns a command: ``(i, command)``, or None (all taken). The observations before the next
        decision time (or a pending command's time) are stored in one go, the window trimmed from the front exactly
        where ``observe`` would trim it; from that time on the observations go through ``observe`` one by one.
        The state afterwards is the one-by-one calls'. (``smoothed_out``: this controller has no smoothed D.)"""
        t = np.asarray(t_s, dtype=float)
        m = t.size
        if not (bool(np.all(np.isfinite(t))) and bool(np.all(np.isfinite(obs[:, 0])))):
            return self._observe_each(t, obs, 0)  # observe names the bad value
        i = 0
        while i < m:
            due = self._next_decision_t if self._pending is None else min(self._next_decision_t, self._pending.t_s)
            j = i + int(np.searchsorted(t[i:], due, side="left"))  # the first observation at t >= due
            if j > i:
                self._store(t[i:j], obs[i:j])
            if j >= m:
                return None
            o = obs[j]
            cmd = self.observe(Observation(float(t[j]), float(o[0]), float(o[1]), float(o[2]), float(o[3]),
                                           float(o[4]), float(o[5])))
            if cmd is not None:
                return j, cmd
            i = j + 1
        return None

    def _observe_each(self, t: FloatArray, obs: FloatArray, i0: int) -> tuple[int, ManeuverCommand] | None:
        for i in range(i0, t.size):
            o = obs[i]
            cmd = self.observe(Observation(float(t[i]), float(o[0]), float(o[1]), float(o[2]), float(o[3]),
                                           float(o[4]), float(o[5])))
            if cmd is not None:
                return i, cmd
        return None

    def _store(self, t: FloatArray, obs: FloatArray) -> None:
        """The rows ``observe`` appends for observations that cannot command (before the next decision or pending
        time), with its trimming of the window's front at the same observations."""
        k = t.size
        n = self._n1 - self._n0
        if self._n1 + k > self._ob.shape[0]:  # room: the window's rows to the front, grown if needed
            cap = self._ob.shape[0]
            while n + k > cap // 2:
                cap *= 2
            grown = np.empty((cap, 6))
            grown[:n] = self._ob[self._n0:self._n1]
            self._ob = grown
            self._n0, self._n1 = 0, n
        n1 = self._n1
        rows = self._ob[n1:n1 + k]
        rows[:, 0] = t
        rows[:, 1:3] = obs[:, 0:2]
        rows[:, 3:6] = obs[:, 3:6]
        keeps = t - self.settings.fit_window_s
        lim = keeps - 3600.0
        q = 0
        while q < k:
            # observe trims at the first observation j with (oldest row's time) < keep_j - 3600 s
            hit = np.flatnonzero(lim[q:] > self._ob[self._n0, 0])
            if hit.size == 0:
                break
            j = q + int(hit[0])
            keep = float(keeps[j])
            self._n0 += int(np.searchsorted(self._ob[self._n0:n1 + j + 1, 0], keep, side="left"))
            self._burns = [b for b in self._burns if b.t_last_s >= keep]
            q = j + 1
        self._n1 = n1 + k

    def _decide(self, t_now: float) -> None:
        st = self.settings
        wall = time.perf_counter()
        span = t_now - max(self._ob[self._n0, 0], self._last_burn_t)  # post-burn data
        if self._c_ref == 0.0:
            self._c_ref = float(np.mean(np.abs(self._profile(t_now).ddot_mps2))) or 1e-9
        self._learn_gain(t_now, span)
        fit_raw = self._fit(t_now)
        self._learn_ratio(t_now, span, fit_raw)
        theta = self.bias_theta
        ratio = 1.0 + float(theta[0])
        fit = fit_raw.corrected(theta)  # the fit against the learnt forecast
        d_hat, v_hat, s_d, s_v, ex, ey, c_hat = (fit.d_m, fit.d_dot_mps, fit.sigma_d_m, fit.sigma_d_dot_mps, fit.ex,
                                                 fit.ey, fit.ddot_offset_mps2)
        profile = self._profile(t_now)
        if np.any(theta):
            profile = DdotProfile(profile.t_s, self._bias_ddot(profile.t_s, profile.ddot_mps2, theta),
                                  source=profile.source + " + learnt bias")
        if st.plan_with_ddot_offset:
            profile = self._corrected(profile, t_now, c_hat)
        model = replace(PredictionModel.from_reference(self.ref, profile), gain_per_s=self.gain_per_s)
        # σ of the estimate a future burn will be computed from (≥ one lock-out of data): the latest fit that
        # spanned it, else the current one extrapolated (σ_D ∝ W^-1/2, σ_Ḋ ∝ W^-3/2 for a line fit)
        w_future = max(st.lockout_s, st.min_fit_s)
        if span >= 0.99 * w_future:
            self._steady = (s_d, s_v)
        if self._steady is not None:
            post_d, post_v = self._steady
        else:
            r = max(span, 1.0) / w_future
            post_d, post_v = s_d * math.sqrt(r), s_v * r ** 1.5
        # a fit the navigation has lost (σ past the envelope's range, e.g. 0.31 m/s of σ_Ḋ seen in a 5-year run) is
        # held at that range: the margins then fill the band and the plan falls back to the greedy's first burn
        s_d, post_d = min(s_d, MAX_SIGMA_D_M), min(post_d, MAX_SIGMA_D_M)
        s_v, post_v = min(s_v, MAX_SIGMA_D_DOT_MPS), min(post_v, MAX_SIGMA_D_DOT_MPS)
        half = 0.5 * (st.d_max_m - st.d_min_m)
        # hysteresis: arcs after a planned burn keep a reserve above D_min the current arc does not, so an error of
        # the executed burn is absorbed instead of answered by a corrective burn at the bottom of the band
        reserve = st.hysteresis_fraction * 2.0 * half
        if st.robust:
            margins = Margins(st.xi, st.epsilon_m, post_d, post_v, max(st.n_sigma, 1.0), sigma_d0_m=s_d,
                              sigma_d_dot0_mps=s_v, lower_reserve_m=reserve)
        else:
            margins = Margins(n_sigma=max(st.n_sigma, 1.0), sigma_d0_m=0.0, lower_reserve_m=reserve)
        if max(margins.offset_m(True), margins.offset_m(False)) + reserve >= 0.5 * half:  # navigation too poor
            margins = Margins(st.xi, st.epsilon_m, 0.0, post_v, st.n_sigma, sigma_d0_m=0.0, sigma_d_dot0_mps=s_v)
        m0 = margins.offset_m(False)
        d_clip = min(max(d_hat, st.d_min_m + m0), st.d_max_m - m0)
        earliest = max(t_now, self._last_burn_t + st.lockout_s)
        # the track keeps drifting while a commanded burn is executed: the top of the band, where burns happen,
        # is lowered by the drift during that latency, at a full arc's rise rate sqrt(2 D'' W) for the largest D''
        # of the next few days
        near = profile.t_s <= t_now + st.top_ddot_window_s + st.ddot_step_s
        rise = max(math.sqrt(2.0 * max(float(np.max(profile.ddot_mps2[near])), 0.0) * (st.d_max_m - st.d_min_m)),
                   v_hat)  # near the top of a long arc whose D̈ fell, the current Ḋ is the faster
        d_top = st.d_max_m - min(rise * st.execution_latency_s, 0.1 * (st.d_max_m - st.d_min_m))
        d_clip = min(d_clip, d_top - m0)
        problem = ControlProblem(model, DriftState(t_now, d_clip, v_hat, ex, ey), st.d_min_m, d_top,
                                 st.horizon_s, margins=margins, min_spacing_s=st.min_spacing_s,
                                 earliest_burn_s=earliest, max_dv_per_burn_mps=st.max_dv_per_burn_mps,
                                 e_tolerance=st.e_tolerance)
        options = self._options
        end = st.mission_end_s
        # the band holds a slack past the end, with no burn in it: by default the time the track takes to rise by the
        # hysteresis reserve at the top, i.e. the final arc ends that reserve below the top
        slack = st.mission_end_slack_s if st.mission_end_slack_s is not None else min(reserve / max(rise, 1e-9), DAY)
        if end is not None and t_now + st.horizon_s > end + slack:
            last = problem.replace(horizon_s=end + slack - t_now, blackouts=((end, end + slack),) if slack else ())
            g_last = greedy_plan(last)
            if g_last.feasible and g_last.count <= 1:
                # the last burn of the mission (or none): nothing is owed for the drift after the end (free terminal)
                problem, options = last, replace(options, terminal="free")
                final = problem.replace(horizon_s=end - t_now, blackouts=())
                g_final = greedy_plan(final) if g_last.count == 1 else None
                if g_final is not None and g_final.feasible and g_final.count == 0:
                    # in the final arc (inside the whole band until the end without a burn) the slack is dropped, as
                    # the reserve at the bottom is for the arcs after a planned burn: errors since the last burn are
                    # absorbed instead of answered by a small burn just before the end
                    problem = final
        kept = self._kept_plan(t_now, problem)
        if kept is not None:  # event-triggered re-planning: the coasting plan still holds (see _kept_plan)
            plan = kept
        else:
            # the count lower bound only for the decisions that command (below): most re-plans only confirm the coast
            plan = solve_problem(problem, options, self._cache, strategy_label="nlp-mpc", with_lower_bound=False)
            if plan.status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED) and problem.margins.lower_reserve_m > 0.0:
                # the reserve is a preference: without room for it (e.g. already above D_max − reserve) plan without
                problem = replace(problem, margins=replace(margins, lower_reserve_m=0.0))
                plan = solve_problem(problem, options, self._cache, strategy_label="nlp-mpc", with_lower_bound=False)
            self.last_problem = problem
            self.last_plan = plan
            self._solved = (t_now, self.gain_per_s, self._last_burn_t, theta)
        first = plan.maneuvers[0] if plan.maneuvers else None
        usable = plan.status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED) or (
            plan.status == PlanStatus.INFEASIBLE and first is not None)
        horizon_next = t_now + st.replan_interval_s
        first_t = plan.maneuvers[0].epoch_s if plan.maneuvers else math.inf
        if first_t - t_now > 2 * DAY:  # coasting: re-plan less often, and again a day before the burn
            horizon_next = t_now + max(st.replan_interval_s, min(st.coast_replan_s, first_t - t_now - DAY))
        source = "nlp"
        second_t = plan.maneuvers[1].epoch_s if len(plan.maneuvers) > 1 else math.inf
        if not usable:  # fall back to the window greedy's first burn (always feasible when it exists)
            g = greedy_plan(problem)
            first_g = g.burns[0] if g.burns and g.feasible else None
            if first_g is not None:
                first = Maneuver(first_g.t_s, first_g.delta_a_m, first_g.delta_ex, first_g.delta_ey)
                usable, source = True, "greedy fallback"
                second_t = g.burns[1].t_s if len(g.burns) > 1 else math.inf
        lower_bound = plan.count_lower_bound
        if usable:
            self._pending = None
            lead = self.command_lead_s if first is not None and (first.delta_ex or first.delta_ey) else 0.0
            if first is not None and first.epoch_s - lead <= horizon_next:
                da = max(-st.max_delta_a_m, min(st.max_delta_a_m, first.delta_a_m))
                if lower_bound is None:
                    lower_bound = count_lower_bound(problem).count
                self._pending = _Pending(max(first.epoch_s - lead, earliest), da, first.delta_ex, first.delta_ey,
                                         f"nlp-mpc ({source}): first of {plan.maneuver_count} planned burns "
                                         f"(lower bound {lower_bound}), {plan.status}")
        self._next_decision_t = horizon_next
        arc_min = math.nan
        if first is not None and usable:
            t_next = second_t if math.isfinite(second_t) else first.epoch_s + 10 * DAY
            t_arc = np.linspace(first.epoch_s, min(t_next, problem.t_end_s), 200)[1:]
            arc_min = float(np.min(model.predict(problem.x0, [first], t_arc).d_m))
        self.decisions.append(MpcDecision(t_now, d_hat, v_hat, s_d, s_v, "kept" if kept is not None else
                                          str(plan.status), plan.maneuver_count,
                                          lower_bound, None if first is None else first.epoch_s,
                                          None if first is None else first.delta_a_m,
                                          time.perf_counter() - wall, self.gain_per_s, c_hat, arc_min, ratio))

    def _kept_plan(self, t_now: float, problem: ControlProblem) -> Plan | None:
        """The last solved plan, if a re-plan now could not change what the controller does (event-triggered
        re-planning). Common conditions: it was solved with the same gain, no burn since, the D̈ bias θ within
        ``keep_tolerance_fraction`` of today's, it is at most ``keep_max_age_s`` old, and its first burn is after
        now. Off with a known mission end. Then either rule:

        * coasting (``keep_coasting_plans``): its first burn is at least ``keep_min_lead_s`` away (so the next
          decision comes ``coast_replan_s`` later either way, and no command is due), the band's top and bottom are
          the same within the tolerance, and the estimate agrees with its prediction for now: |ΔD| and
          |ΔḊ| × (time to its first burn) within ``keep_tolerance_fraction`` of the band width;
        * before a burn (``keep_near_burns``): a decision only acts through the command it schedules (a first burn
          due before the next decision time) and the next decision time it sets (6 h once the first burn is at most
          2 days away, else 1 day). The first burn of the plan ends the first arc where the track, rising at Ḋ_b
          there, meets the first arc's upper limit U (the band's top less the first arc's navigation envelope).
          The change since the solve moves that meeting by at most δt = (|ΔD| + |ΔḊ| τ + |ΔU|)/Ḋ_b (τ the time to
          the burn, ΔD, ΔḊ the estimate against the plan's prediction for now, ΔU at the burn). The plan is kept
          when, moved by ±δt, its first burn (less the command lead) is more than ``keep_guard_s`` after the next
          decision time and more than ``keep_guard_s`` from the 2-day threshold of that time: a re-plan would
          then schedule nothing and set the same next decision time. Only for a rising track (Ḋ_b > 0) and
          |ΔD| + |ΔḊ| τ + |ΔU| within a tenth of the band.
        """
        st = self.settings
        plan, last, solved = self.last_plan, self.last_problem, self._solved
        if plan is None or last is None or solved is None or st.mission_end_s is not None or not (
                st.keep_coasting_plans or st.keep_near_burns):
            return None
        if plan.status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED) or not plan.maneuvers:
            return None
        t_solved, gain, last_burn, theta = solved
        first = plan.maneuvers[0]
        t_b = first.epoch_s
        lead = t_b - t_now
        if gain != self.gain_per_s or last_burn != self._last_burn_t or lead <= 0.0 \
                or float(np.max(np.abs(theta - self.bias_theta))) > st.keep_tolerance_fraction \
                or t_now - t_solved > st.keep_max_age_s:
            return None
        pred = last.model.predict(last.x0, [], [t_now, t_b])  # coasting: its first burn is after t_now
        dd = abs(problem.x0.d_m - float(pred.d_m[0]))
        dv = abs(problem.x0.d_dot_mps - float(pred.d_dot_mps[0]))
        width = st.d_max_m - st.d_min_m
        tol = st.keep_tolerance_fraction * width
        min_lead = max(st.keep_min_lead_s, st.coast_replan_s + 2 * DAY)  # a fresh plan would coast a full interval
        if st.keep_coasting_plans and lead >= min_lead and abs(problem.d_max_m - last.d_max_m) <= tol \
                and abs(problem.d_min_m - last.d_min_m) <= tol and dd <= tol and dv * lead <= tol:
            return plan
        if not st.keep_near_burns:
            return None
        v_b = float(pred.d_dot_mps[1])
        if not v_b > 0.0:
            return None

        def upper(p: ControlProblem) -> float:  # the first arc's upper limit at the first burn
            return p.d_max_m - float(p.margins.envelope(p.model.numpy_ops(), p.model.gain_per_s, p.x0.t_s, t_b, False))

        shift = dd + dv * lead + abs(upper(problem) - upper(last))
        if shift > 0.1 * width:
            return None
        dt = shift / v_b
        nxt = t_now + (st.replan_interval_s if lead <= 2 * DAY else
                       max(st.replan_interval_s, min(st.coast_replan_s, lead - DAY)))
        cmd_lead = self.command_lead_s if (first.delta_ex or first.delta_ey) else 0.0
        if t_b - cmd_lead - dt - st.keep_guard_s <= nxt or abs(lead - 2 * DAY) <= dt + st.keep_guard_s:
            return None
        return plan

    def _learn_ratio(self, t_now: float, span: float, fit: _Fit) -> None:
        """The ratio ρ of the observed to the forecast D̈, learnt from the controller's own navigation: between two
        decisions of one arc (no burn between, each fit spanning a full lock-out of post-burn data, at least
        ``ratio_min_interval_s`` apart) the fitted Ḋ̂ changed by ΔḊ̂ where the forecast says ΔI1 = ∫D̈ dt. Both
        Ḋ̂ are taken from fits against the forecast times the current ρ (``_Fit.scaled``: a fit against the wrong
        curvature biases Ḋ̂ by a share of the D̈ error that grows with its window, 1-2 days after a burn), so the
        increment measures the truth's. ρ is the weighted least squares of ΔḊ̂ = ρ ΔI1 (weights 1/(σ_Ḋ1² + σ_Ḋ2²
        + (``ratio_model_sigma`` ΔI1)²)) with exponential forgetting (``ratio_tau_s``) and the prior ρ = 1 of 1-σ
        ``ratio_prior_sigma`` (not forgotten), samples more than ``ratio_huber`` σ off the estimate down-weighted
        (Huber); clipped to ``ratio_bounds``. A forecast of the wrong level (an F10.7
        scale error) gives a constant ρ; a phase error of the 27-day oscillation a ρ that the forgetting follows."""
        st = self.settings
        if not st.learn_ddot_ratio or span < 0.99 * max(st.lockout_s, st.min_fit_s):
            return
        anchor = self._ratio_anchor
        sens_v = np.array(fit.d_dot_per_bias_mps)
        here = (t_now, fit.d_dot_mps, sens_v, fit.sigma_d_dot_mps, self._last_burn_t)
        if anchor is None or anchor[4] != self._last_burn_t:
            self._ratio_anchor = here  # the first full fit of this arc
            return
        t_a, v_a, sv_a, sig_a, _ = anchor
        if t_now - t_a < st.ratio_min_interval_s:
            return
        self._ratio_anchor = here
        theta = self.bias_theta
        y = (fit.d_dot_mps + float(theta @ sens_v)) - (v_a + float(theta @ sv_a))  # both against the same bias
        ops = NumpyOps(self._profile(t_a, t_now, prune=False))
        x = float(ops.i1(t_now)) - float(ops.i1(t_a))
        h = np.array([x, 0.0, 0.0])
        if st.bias_period_s is not None:
            om = 2.0 * math.pi / st.bias_period_s
            h[1] = self._c_ref * (math.sin(om * t_now) - math.sin(om * t_a)) / om
            h[2] = self._c_ref * (math.cos(om * t_a) - math.cos(om * t_now)) / om
        var = fit.sigma_d_dot_mps ** 2 + sig_a ** 2 + (st.ratio_model_sigma * x) ** 2
        if not (math.isfinite(x) and math.isfinite(y) and var > 0.0) or x == 0.0:
            return
        decay = math.exp(-(t_now - self._ratio_t) / st.ratio_tau_s) if math.isfinite(self._ratio_t) else 0.0
        r = y - x  # the increment's part the forecast does not explain, model θ · h
        # Huber weight: a sample more than ratio_huber σ off the current model (e.g. a fit window straddling a step
        # of D̈ the forecast grid smooths) counts as one exactly that far off
        resid = abs(r - float(theta @ h)) / math.sqrt(var)
        if resid > st.ratio_huber:
            var *= resid / st.ratio_huber
        self._bias_m = self._bias_m * decay + np.outer(h, h) / var
        self._bias_v = self._bias_v * decay + h * r / var
        self._ratio_t = t_now
        self.ratio_samples.append((t_now, y / x, x * x / var))

    def _learn_gain(self, t_now: float, span: float) -> None:
        """Once a full lock-out of post-burn data exists, the last burn's Ḋ jump fitted without its prior
        (``_fit(jump_prior=False)``: the data before and after the burn) updates the gain; jumps more than
        20 % off the prior (a burn too small to measure, a fit upset by noise) are not used."""
        st = self.settings
        if not self._burns or self._burns[-1].learnt or not st.learn_gain \
                or span < 0.99 * max(st.lockout_s, st.min_fit_s):
            return
        b = self._burns[-1]
        b.learnt = True
        if b.delta_a_m == 0.0 or self._ob[self._n0, 0] > b.t_first_s - st.min_fit_s:
            return  # no pre-burn data to compare with
        jump = self._fit(t_now, jump_prior=False).corrected(self.bias_theta).last_jump_mps
        g = jump / b.delta_a_m
        if not math.isfinite(g):
            return
        self.gain_samples.append((b.t_jump_s, b.delta_a_m, g))
        if abs(g / self.gain_prior_per_s - 1.0) <= 0.2:
            self._gain_num += g * b.delta_a_m ** 2
            self._gain_den += b.delta_a_m ** 2
