"""Galski & Orlando's autonomous ground-track control procedure (the "variable-amplitude" law) and
the constant-amplitude law of their earlier study ([1] of the paper, Galski, Orlando & Kuga 2001).

Both controllers implement :class:`planner.controller.Controller` and share the same front end:

* **Smoothing (Eqs 2-3)** - a weighted moving average with N = INT(dt_S / dt_C) (rounded to the
  nearest integer) and running sums S1, S2 (k < N, Eq 2) or S3, S4 (k >= N, Eq 3)::

      k <  N:  Dbar_k = (S1 + w_k D_k) / (S2 + w_k),            S1 = sum_{j<k} w_j D_j,  S2 = sum_{j<k} w_j
      k >= N:  Dbar_k = (f S3 + w_k D_k) / (f S4 + w_k),        f = (N - 1)/N,
               S3 = sum_{j=k-N}^{k-1} w_j D_j,  S4 = sum_{j=k-N}^{k-1} w_j

  S3 and S4 are kept as exact windowed sums (the sample leaving the window is subtracted), which is
  what the paper's definitions say; the paper's remark that "only S1..S4 need to be stored" suggests
  the on-board version approximated the subtraction, which we do not. Weights are
  ``w = 1/sigma^2`` (``weighting="inverse_variance"``) or 1 (``"unit"``, the paper's section-3 runs).
  The paper writes "k > N" for Eq 3; at k = N both equations are defined and we use Eq 3.
* **Eq 4** - Ddot_k = (Dbar_k - Dbar_{k-1}) / (t_k - t_{k-1}), smoothed again with Eqs 2-3 using its
  own window (dt_S of D-dot) to give Dbar-dot. After a restart the first D-dot needs two D samples.
* **Restart** - after each executed maneuver both smoothers are reset (S1 = S2 = S3 = S4 = 0, k = 0).
* **Triggers (Eqs 5-7)** - a maneuver is needed when Dbar(t_k) > D_max - n sigma(t_k) (Eq 6) or
  when the parabola of Eq 5, Dbar + Dbar-dot dt + D-ddot dt^2 / 2, predicts that for t_{k+1} = t_k +
  dt_C (Eq 7). D-ddot comes from a :class:`planner.ddot.DdotModel` at the current time.
  sigma(t_k) is the standard deviation of Dbar(t_k) propagated from the observation sigmas.
* **Rate limits** - no command within ``lockout_s`` (24 h in the paper) of the last executed
  maneuver, at most one command per ``min_spacing_s`` (one orbit), and none before ``warmup_s`` of
  smoothed samples exist after a (re)start (default: the D window, i.e. Eq 3 is in use). With the
  paper's settings the 24 h lockout dominates after every maneuver.

The variable-amplitude law (Eqs 8-13) chooses the new drift rate so that the parabola after the burn
touches D_min exactly once::

    Dbar-dot(t_M+) = -sqrt(2 D-ddot (Dbar(t_M) - D_min))                      (Eq 12)
    Delta a        = -(T_te / 3 pi) (a_R / a_e) (Dbar-dot(t_M+) - Dbar-dot(t_M-))   (Eq 13)

Only positive Delta a is commanded. The corresponding tangential burn is Eq 14,
dV_T = Delta a V / (2 a_R) (:func:`tangential_dv_mps`); the closed-loop simulator realises it.

Optional ``lag_compensation`` (not in the paper, default off): a moving average of a parabola is the
parabola at the window's weighted mean time, i.e. Dbar lags D by about dt_S/2 and Dbar-dot lags D-dot
by about (dt_S,D + dt_S,Ddot)/2. With compensation the estimates are moved forward to t_k with the
model D-ddot (exact for a parabola once both windows are full). Without it the post-maneuver minimum
lands above D_min by roughly D-dot*tau_D + 2 |Dbar-dot+| D-ddot tau_Ddot / (2 D-ddot) - the paper's
behaviour, on the safe side.

Size (~820 lines, ~50 of them this docstring): the paper's two laws and their one front end. The compiled front
end (Eqs 2-7 over the controller's state arrays, ``_front_end``) and the Python controllers that own those
arrays change together: the arrays' layout is their interface, and the bit-for-bit test of the compiled
equations against the plain-Python ones (tests/planner/test_galski_block.py) covers both sides at once.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np
import numpy.typing as npt

from models.constants import R_EARTH
from models.errors import InputError
from models.reference import ReferenceOrbit
from planner.controller import ManeuverCommand, Observation
from planner.ddot import DdotModel, TabulatedDdot

Weighting = Literal["unit", "inverse_variance"]
WEIGHTINGS: tuple[str, ...] = ("unit", "inverse_variance")
SECONDS_PER_DAY = 86400.0  # s
FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


# --------------------------------------------------------------------------------------------------
# Eqs 2-3: the weighted moving average
# --------------------------------------------------------------------------------------------------


class WeightedMovingAverage:
    """Galski Eqs 2-3 with window N (number of previous samples kept in S3, S4).

    Besides S1..S4 (value and weight sums) it keeps, for diagnostics and lag compensation, the
    weighted sum of sample times and of ``w^2 sigma^2`` (the variance of the weighted mean).
    Times are stored relative to the time of the first sample after a reset. The running sums are
    re-added exactly from the stored window every N updates so rounding cannot accumulate.
    """

    def __init__(self, n: int) -> None:
        if not (isinstance(n, int) and n >= 1):
            raise InputError(f"n: {n!r} is outside the allowed range: an integer >= 1 samples")
        self.n = n
        self._buf: deque[tuple[float, float, float, float]] = deque()  # (tau, x, w, w^2 s^2)
        self.reset()

    def reset(self) -> None:
        """Restart (S1 = S2 = S3 = S4 = 0, k = 0)."""
        self._buf.clear()
        self._sx = self._sw = self._st = self._sv = 0.0
        self.k = 0  # index of the next sample (number of samples since the reset)
        self._t0: float | None = None
        self._since_resum = 0
        self.value = math.nan
        self.sigma = math.nan
        self.mean_time_s = math.nan

    @property
    def full(self) -> bool:
        """True once Eq 3 (the full window) is in use."""
        return self.k > self.n

    def update(self, t_s: float, x: float, w: float = 1.0, sigma: float = 0.0) -> float:
        """Process sample ``k`` at ``t_s`` and return the smoothed value (Eq 2 if k < N, else Eq 3)."""
        if self._t0 is None:
            self._t0 = t_s
        tau = t_s - self._t0
        f = 1.0 if self.k < self.n else (self.n - 1) / self.n
        # Eq 2 (f = 1; S1, S2 over all previous samples) or Eq 3 (f = (N-1)/N; S3, S4 over N samples)
        num = f * self._sx + w * x
        den = f * self._sw + w
        self.value = num / den
        self.mean_time_s = self._t0 + (f * self._st + w * tau) / den
        self.sigma = math.sqrt(max(f * f * self._sv + w * w * sigma * sigma, 0.0)) / den
        # store sample k, drop sample k - N from the window
        item = (tau, x, w, w * w * sigma * sigma)
        self._buf.append(item)
        self._sx += w * x
        self._sw += w
        self._st += w * tau
        self._sv += item[3]
        if len(self._buf) > self.n:
            t_old, x_old, w_old, v_old = self._buf.popleft()
            self._sx -= w_old * x_old
            self._sw -= w_old
            self._st -= w_old * t_old
            self._sv -= v_old
        self._since_resum += 1
        if self._since_resum >= self.n:
            self._resum()
        self.k += 1
        return self.value

    def _resum(self) -> None:
        self._sx = math.fsum(w * x for _, x, w, _ in self._buf)
        self._sw = math.fsum(w for _, _, w, _ in self._buf)
        self._st = math.fsum(w * t for t, _, w, _ in self._buf)
        self._sv = math.fsum(v for *_, v in self._buf)
        self._since_resum = 0


def window_samples(window_s: float, dt_c_s: float) -> int:
    """N = INT(dt_S / dt_C), rounded to the nearest integer (Galski, after Eq 3); at least 1."""
    return max(1, int(math.floor(window_s / dt_c_s + 0.5)))


def ripple_matched_window_s(window_s: float, period_s: float, dt_c_s: float, harmonic: int = 2) -> float:
    """A window near ``window_s`` whose Eq 2-3 filter nulls the ``harmonic`` x orbital-frequency ripple.

    In steady state Eq 3 weights the N previous samples by (N-1)/N and the current one by 1: nearly a
    boxcar of N + 1 samples, which cancels a sinusoid of period P when (N + 1) dt_C is a whole number
    of periods. Returns N dt_C (so that INT(window / dt_C) = N) with (N + 1) dt_C closest to m P,
    m = the number of periods nearest to ``window_s`` (at least 1). Not part of the paper: its 3 h
    window for D (3.59 ripple periods at dt_C = 3 min) passes ~8 % of the 2u ripple.
    """
    for name, v in (("window_s", window_s), ("period_s", period_s), ("dt_c_s", dt_c_s)):
        _check_positive(name, v, "s")
    if not (isinstance(harmonic, int) and harmonic >= 1):
        raise InputError(f"harmonic: {harmonic!r} is outside the allowed range: an integer >= 1")
    ripple = period_s / harmonic
    m = max(1, round(window_s / ripple))
    n = max(1, round(m * ripple / dt_c_s) - 1)
    return n * dt_c_s


# --------------------------------------------------------------------------------------------------
# Eqs 5, 12-14
# --------------------------------------------------------------------------------------------------


def predict_drift_m(d_m: float, ddot_mps: float, dddot_mps2: float, dt_s: float) -> float:
    """Galski Eq 5: the parabola D + D-dot dt + D-ddot dt^2 / 2."""
    return d_m + ddot_mps * dt_s + 0.5 * dddot_mps2 * dt_s * dt_s


def target_drift_rate_mps(d_m: float, dddot_mps2: float, d_min_m: float) -> float:
    """Galski Eq 12: the post-maneuver D-dot whose parabola touches D_min once (Eq 10).

    ``-sqrt(2 D-ddot (D - D_min))``; 0 when D <= D_min or D-ddot <= 0 (no return to D_min possible).
    """
    return -math.sqrt(2.0 * max(dddot_mps2, 0.0) * max(d_m - d_min_m, 0.0))


def delta_d_dot_for_delta_a_mps(delta_a_m: float, ref: ReferenceOrbit) -> float:
    """Inverse of Eq 13: the change of D-dot (m/s) produced by a change of a (m); negative for a raise."""
    return -3.0 * math.pi * R_EARTH * delta_a_m / (ref.nodal_day_s * ref.a_m)


def arc_target_drift_rate_mps(d_m: float, d_min_m: float, ddot: DdotModel, t_s: float,
                               step_s: float = 3600.0, max_arc_s: float = 400 * SECONDS_PER_DAY) -> float:
    """Eq 12 for a D-ddot that varies along the arc (the forecast's), exactly.

    With D'(t_M+) = -I0(T) and D(T) = D_min at the minimum T (D'(T) = 0), integrating by parts:
    D(t_M) - D_min = I1(T) with I0(T) = int_0^T Dddot, I1(T) = int_0^T s Dddot(t_M + s) ds.
    T is the first time I1 reaches D - D_min (trapezoid sums on a ``step_s`` grid, linear inside the
    last step). For constant D-ddot this is Eq 12: T = sqrt(2 (D - D_min)/Dddot), D'+ = -Dddot T."""
    need = d_m - d_min_m
    if need <= 0.0:
        return 0.0
    s = np.arange(0.0, max_arc_s + step_s, step_s)
    dd = np.array([max(ddot.ddot_mps2(t_s + float(x)), 0.0) for x in s])
    i0 = np.concatenate(([0.0], np.cumsum(0.5 * (dd[1:] + dd[:-1]) * step_s)))
    f = s * dd
    i1 = np.concatenate(([0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * step_s)))
    k = int(np.searchsorted(i1, need))
    if k >= len(s):
        return -float(i0[-1])  # the band is not reached within max_arc_s: the longest arc
    w = (need - i1[k - 1]) / (i1[k] - i1[k - 1])
    return -float(i0[k - 1] + w * (i0[k] - i0[k - 1]))


def delta_a_for_drift_rate_change_m(ddot_plus_mps: float, ddot_minus_mps: float, ref: ReferenceOrbit) -> float:
    """Galski Eq 13: Delta a = -(T_te / 3 pi)(a_R / a_e)(D-dot+ - D-dot-)."""
    return -(ref.nodal_day_s / (3.0 * math.pi)) * (ref.a_m / R_EARTH) * (ddot_plus_mps - ddot_minus_mps)


def galski_delta_a_m(d_m: float, ddot_mps: float, dddot_mps2: float, d_min_m: float,
                     ref: ReferenceOrbit) -> float:
    """Eqs 12-13 together: the semi-major-axis increment that makes min D after the burn = D_min."""
    return delta_a_for_drift_rate_change_m(target_drift_rate_mps(d_m, dddot_mps2, d_min_m), ddot_mps, ref)


def time_of_minimum_s(ddot_plus_mps: float, dddot_mps2: float) -> float:
    """Galski Eq 11: t_min - t_M = -D-dot(t_M+) / D-ddot (inf when D-ddot <= 0)."""
    return -ddot_plus_mps / dddot_mps2 if dddot_mps2 > 0.0 else math.inf


def tangential_dv_mps(delta_a_m: float, ref: ReferenceOrbit, speed_mps: float | None = None) -> float:
    """Galski Eq 14: dV_T = Delta a V / (2 a_R) (V defaults to the reference circular speed)."""
    v = ref.speed_mps if speed_mps is None else speed_mps
    return delta_a_m * v / (2.0 * ref.a_m)


# --------------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------------


def _check_positive(field: str, value: float, unit: str, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)
    if not ok:
        rng = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{field}: {value!r} is outside the allowed range: finite, {rng} {unit}".rstrip())


def _check_common(prefix: str, d_max_m: float, smoothing_d_s: float, smoothing_ddot_s: float, dt_c_s: float,
                  n_sigma: float, lockout_s: float, min_spacing_s: float | None, warmup_s: float | None,
                  weighting: str) -> None:
    if not math.isfinite(d_max_m):
        raise InputError(f"{prefix}.d_max_m: {d_max_m!r} is outside the allowed range: finite metres")
    _check_positive(f"{prefix}.dt_c_s", dt_c_s, "s")
    for name, val in (("smoothing_d_s", smoothing_d_s), ("smoothing_ddot_s", smoothing_ddot_s)):
        _check_positive(f"{prefix}.{name}", val, "s")
        if val < 0.5 * dt_c_s:
            raise InputError(f"{prefix}.{name}: {val!r} s is outside the allowed range: >= dt_c_s / 2 = "
                             f"{0.5 * dt_c_s:g} s (the window must hold at least one sample)")
    _check_positive(f"{prefix}.n_sigma", n_sigma, "", allow_zero=True)
    _check_positive(f"{prefix}.lockout_s", lockout_s, "s", allow_zero=True)
    if min_spacing_s is not None:
        _check_positive(f"{prefix}.min_spacing_s", min_spacing_s, "s")
    if warmup_s is not None:
        _check_positive(f"{prefix}.warmup_s", warmup_s, "s", allow_zero=True)
    if weighting not in WEIGHTINGS:
        raise InputError(f"{prefix}.weighting: {weighting!r} is not one of {', '.join(WEIGHTINGS)}")


@dataclass(frozen=True)
class GalskiSettings:
    """Parameters of the variable-amplitude procedure (section 3 values in brackets).

    d_max_m, d_min_m: control limits of Eqs 6-7 and 12 [+-3900 m or +-100 m].
    smoothing_d_s, smoothing_ddot_s: dt_S windows for D and D-dot [3 h/6 h, 8 h/20 h, 8 h/40 h].
    dt_c_s: interval between observations used by the controller [180 s].
    n_sigma: n of Eqs 6-7 [0]. lockout_s: no maneuver this long after one [24 h].
    min_spacing_s: at most one command per this interval [one orbit; None = the reference period].
    max_delta_a_m: optional cap on one command's Delta a (None = no cap).
    warmup_s: smoothed data required after a (re)start before any command (None = smoothing_d_s).
    weighting: "unit" (w = 1, the paper's runs) or "inverse_variance" (w = 1/sigma^2).
    lag_compensation: move the smoothed estimates to t_k (not in the paper; see the module notes).
    ddot_mode: "instant" (the paper: Eq 12 with D-ddot at the maneuver, assumed constant) or "arc"
        (Eq 12 generalised to the forecast's time-varying D-ddot over the coming arc, see
        ``arc_target_drift_rate_mps``; not in the paper).
    """

    d_max_m: float
    d_min_m: float
    smoothing_d_s: float
    smoothing_ddot_s: float
    dt_c_s: float = 180.0
    n_sigma: float = 0.0
    lockout_s: float = SECONDS_PER_DAY
    min_spacing_s: float | None = None
    max_delta_a_m: float | None = None
    warmup_s: float | None = None
    weighting: Weighting = "unit"
    lag_compensation: bool = False
    ddot_mode: str = "instant"

    def __post_init__(self) -> None:
        if self.ddot_mode not in ("instant", "arc"):
            raise InputError(f"settings.ddot_mode: {self.ddot_mode!r} is not one of instant, arc")
        _check_common("settings", self.d_max_m, self.smoothing_d_s, self.smoothing_ddot_s, self.dt_c_s,
                      self.n_sigma, self.lockout_s, self.min_spacing_s, self.warmup_s, self.weighting)
        if not (math.isfinite(self.d_min_m) and self.d_min_m < self.d_max_m):
            raise InputError(f"settings.d_min_m: {self.d_min_m!r} is outside the allowed range: finite, "
                             f"< d_max_m = {self.d_max_m!r} m")
        if self.max_delta_a_m is not None:
            _check_positive("settings.max_delta_a_m", self.max_delta_a_m, "m")

    @property
    def n_d(self) -> int:
        """Window N for D (Eqs 2-3)."""
        return window_samples(self.smoothing_d_s, self.dt_c_s)

    @property
    def n_ddot(self) -> int:
        """Window N for D-dot (Eqs 2-3 applied to Eq 4)."""
        return window_samples(self.smoothing_ddot_s, self.dt_c_s)


@dataclass(frozen=True)
class ConstantAmplitudeSettings:
    """Parameters of the constant-amplitude law (ref [1] of Galski & Orlando): same front end,
    fixed ``step_m`` per maneuver [3 m moderate, 4 m critical]. The paper's [1] runs applied up to
    about one maneuver per orbit, so the default lockout is 0 (warm-up and spacing still apply)."""

    step_m: float
    d_max_m: float
    smoothing_d_s: float
    smoothing_ddot_s: float
    dt_c_s: float = 180.0
    n_sigma: float = 0.0
    lockout_s: float = 0.0
    min_spacing_s: float | None = None
    warmup_s: float | None = None
    weighting: Weighting = "unit"
    lag_compensation: bool = False

    def __post_init__(self) -> None:
        _check_positive("settings.step_m", self.step_m, "m")
        _check_common("settings", self.d_max_m, self.smoothing_d_s, self.smoothing_ddot_s, self.dt_c_s,
                      self.n_sigma, self.lockout_s, self.min_spacing_s, self.warmup_s, self.weighting)

    @property
    def n_d(self) -> int:
        return window_samples(self.smoothing_d_s, self.dt_c_s)

    @property
    def n_ddot(self) -> int:
        return window_samples(self.smoothing_ddot_s, self.dt_c_s)


@dataclass(frozen=True)
class DriftEstimate:
    """The smoothed state after one observation (for diagnostics and analytics)."""

    t_s: float
    d_bar_m: float  # Dbar(t_k), Eqs 2-3 (lag-compensated if enabled)
    d_dot_bar_mps: float  # Dbar-dot(t_k), Eq 4 smoothed by Eqs 2-3 (nan until available)
    d_ddot_mps2: float  # from the DdotModel at t_k (0 if the controller has none)
    sigma_m: float  # standard deviation of Dbar(t_k)
    predicted_next_m: float  # Eq 5 at t_k + dt_C (nan until D-dot is available)
    n_d_samples: int  # samples in the D smoother since the last restart
    n_ddot_samples: int  # samples in the D-dot smoother since the last restart


# --------------------------------------------------------------------------------------------------
# The front end compiled (issue 18): Eqs 2-4 and the Eq 6-7 triggers over a block of observations
# --------------------------------------------------------------------------------------------------
# The controller's state lives in two arrays and two ring buffers so that one compiled call can process a
# block of observations (the closed loop computes many steps ahead); the arithmetic is WeightedMovingAverage's
# and SmoothedTriggerController's, operation for operation (bit for bit: tests/planner/test_galski.py).
# Float state: last_t, restart_t, prev_t, prev_dbar, prev_tbar, last_exec_t, last_cmd_t, then per smoother
# (offset 7 for D, 15 for D-dot) sx, sw, st, sv, t0, value, sigma, mean_time.
# Int state: has_last_t, has_restart_t, has_prev, then per smoother (offset 3 for D, 8 for D-dot)
# k, since_resum, head, count, has_t0.
_F_LAST_T, _F_RESTART_T, _F_PREV_T, _F_PREV_D, _F_PREV_TBAR, _F_LAST_EXEC, _F_LAST_CMD = range(7)
_F_D, _F_DD = 7, 15
_I_LAST_T, _I_RESTART_T, _I_PREV = range(3)
_I_D, _I_DD = 3, 8
_NF, _NI = 23, 13
# per-step outputs: d_est, ddot_est, dddot, sigma, predicted_next, n_d_samples, n_ddot_samples, threshold
_NOUT = 8


@numba.njit(cache=True)
def _fsum(v: FloatArray, m: int) -> float:  # pragma: no cover - compiled
    """``math.fsum`` of v[:m] (CPython's algorithm: Shewchuk's partials, correctly rounded; finite inputs)."""
    p = np.empty(m + 1)
    n = 0
    for idx in range(m):
        x = v[idx]
        i = 0
        for j in range(n):
            y = p[j]
            if abs(x) < abs(y):
                x, y = y, x
            hi = x + y
            yr = hi - x
            lo = y - yr
            if lo != 0.0:
                p[i] = lo
                i += 1
            x = hi
        n = i
        if x != 0.0:
            p[n] = x
            n += 1
    hi = 0.0
    if n > 0:
        n -= 1
        hi = p[n]
        lo = 0.0
        while n > 0:
            x = hi
            n -= 1
            y = p[n]
            hi = x + y
            yr = hi - x
            lo = y - yr
            if lo != 0.0:
                break
        if n > 0 and ((lo < 0.0 and p[n - 1] < 0.0) or (lo > 0.0 and p[n - 1] > 0.0)):
            y = lo * 2.0
            x = hi + y
            yr = x - hi
            if y == yr:
                hi = x
    return float(hi)


@numba.njit(cache=True)
def _wma_update(fs: FloatArray, fo: int, ist: IntArray, io: int, buf: FloatArray, n: int, t_s: float, x: float,
                w: float, sigma: float, scratch: FloatArray) -> float:  # pragma: no cover - compiled
    """WeightedMovingAverage.update on the state at offsets fo (floats), io (ints) and the ring buffer."""
    if ist[io + 4] == 0:
        fs[fo + 4] = t_s
        ist[io + 4] = 1
    t0 = fs[fo + 4]
    tau = t_s - t0
    k = ist[io]
    f = 1.0 if k < n else (n - 1) / n
    num = f * fs[fo] + w * x
    den = f * fs[fo + 1] + w
    value = num / den
    fs[fo + 5] = value
    fs[fo + 7] = t0 + (f * fs[fo + 2] + w * tau) / den
    fs[fo + 6] = math.sqrt(max(f * f * fs[fo + 3] + w * w * sigma * sigma, 0.0)) / den
    cap = n + 1
    head, count = ist[io + 2], ist[io + 3]
    slot = (head + count) % cap
    v = w * w * sigma * sigma
    buf[slot, 0] = tau
    buf[slot, 1] = x
    buf[slot, 2] = w
    buf[slot, 3] = v
    count += 1
    fs[fo] += w * x
    fs[fo + 1] += w
    fs[fo + 2] += w * tau
    fs[fo + 3] += v
    if count > n:
        fs[fo] -= buf[head, 2] * buf[head, 1]
        fs[fo + 1] -= buf[head, 2]
        fs[fo + 2] -= buf[head, 2] * buf[head, 0]
        fs[fo + 3] -= buf[head, 3]
        head = (head + 1) % cap
        count -= 1
    ist[io + 2], ist[io + 3] = head, count
    ist[io + 1] += 1
    if ist[io + 1] >= n:  # _resum: the sums re-added exactly from the window
        for c in range(4):
            for j in range(count):
                s = (head + j) % cap
                if c == 0:
                    scratch[j] = buf[s, 2] * buf[s, 1]
                elif c == 1:
                    scratch[j] = buf[s, 2]
                elif c == 2:
                    scratch[j] = buf[s, 2] * buf[s, 0]
                else:
                    scratch[j] = buf[s, 3]
            fs[fo + c] = _fsum(scratch, count)
        ist[io + 1] = 0
    ist[io] = k + 1
    return float(value)


@numba.njit(cache=True)
def _front_end(t: FloatArray, d: FloatArray, sig: FloatArray, dddot: FloatArray, i0: int, inverse_variance: bool,
               lag_compensation: bool, n_d: int, n_dd: int, n_sigma: float, d_max: float, dt_c: float,
               warmup: float, lockout: float, min_spacing: float, triggers: bool, fs: FloatArray, ist: IntArray,
               buf_d: FloatArray, buf_dd: FloatArray, out: FloatArray) -> int:  # pragma: no cover - compiled
    """SmoothedTriggerController._smooth (and, with ``triggers``, the rate limits and Eqs 6-7 of ``observe``)
    for observations i0, i0 + 1, ...; returns the first index whose triggers fire (its state and ``out`` row
    are those after its smoothing) or -1 when none did. ``out[i]``: see _NOUT."""
    scratch = np.empty(max(n_d, n_dd) + 1)
    for i in range(i0, t.size):
        ti = t[i]
        s = sig[i]
        w = 1.0 / (s * s) if inverse_variance else 1.0
        fs[_F_LAST_T] = ti
        ist[_I_LAST_T] = 1
        if ist[_I_RESTART_T] == 0:
            fs[_F_RESTART_T] = ti
            ist[_I_RESTART_T] = 1
        d_bar = _wma_update(fs, _F_D, ist, _I_D, buf_d, n_d, ti, d[i], w, s, scratch)
        t_bar = fs[_F_D + 7]
        if ist[_I_PREV] == 1:  # Eq 4, then Eqs 2-3 again
            ddot_raw = (d_bar - fs[_F_PREV_D]) / (ti - fs[_F_PREV_T])
            _wma_update(fs, _F_DD, ist, _I_DD, buf_dd, n_dd, 0.5 * (t_bar + fs[_F_PREV_TBAR]), ddot_raw, 1.0, 0.0,
                        scratch)
        fs[_F_PREV_T] = ti
        fs[_F_PREV_D] = d_bar
        fs[_F_PREV_TBAR] = t_bar
        ist[_I_PREV] = 1
        dd_k = ist[_I_DD]
        dd3 = dddot[i]
        d_est = d_bar
        ddot_est = fs[_F_DD + 5] if dd_k else math.nan
        if lag_compensation and dd_k:
            ddot_est = ddot_est + dd3 * (ti - fs[_F_DD + 7])
            tau = ti - t_bar
            d_est = d_bar + ddot_est * tau - 0.5 * dd3 * tau * tau
        pred = (d_est + ddot_est * dt_c + 0.5 * dd3 * dt_c * dt_c) if dd_k else math.nan  # Eq 5
        sigma_m = fs[_F_D + 6]
        threshold = d_max - n_sigma * sigma_m
        out[i, 0] = d_est
        out[i, 1] = ddot_est
        out[i, 2] = dd3
        out[i, 3] = sigma_m
        out[i, 4] = pred
        out[i, 5] = ist[_I_D]
        out[i, 6] = dd_k
        out[i, 7] = threshold
        if not triggers:
            continue
        # _may_command: D-dot available, warm-up, lockout, spacing
        if dd_k < 1 or ti - fs[_F_RESTART_T] < warmup - 1e-9 or ti - fs[_F_LAST_EXEC] < lockout:
            continue
        if not ti - fs[_F_LAST_CMD] >= min_spacing:
            continue
        if d_est > threshold or pred > threshold:  # Eq 6, Eq 7
            return i
    return -1


# --------------------------------------------------------------------------------------------------
# Controllers
# --------------------------------------------------------------------------------------------------


class SmoothedTriggerController(ABC):
    """Shared front end: Eqs 2-4 smoothing with restart, Eqs 5-7 triggers and rate limits.
    Subclasses decide the size of the correction (``_command``).

    The smoothing and the triggers are one compiled routine (``_front_end``, the arithmetic of
    :class:`WeightedMovingAverage` operation for operation) over the controller's state arrays, so that
    ``observe_block`` can take a whole block of observations in one call (issue 18); ``observe`` is the same
    routine on one observation."""

    name: str = "smoothed-trigger"

    def __init__(self, ref: ReferenceOrbit, ddot: DdotModel | None, d_max_m: float, smoothing_d_s: float,
                 smoothing_ddot_s: float, dt_c_s: float, n_sigma: float, lockout_s: float,
                 min_spacing_s: float | None, warmup_s: float | None, weighting: str,
                 lag_compensation: bool) -> None:
        self.ref = ref
        self.ddot = ddot
        self.d_max_m = d_max_m
        self.dt_c_s = dt_c_s
        self.n_sigma = n_sigma
        self.lockout_s = lockout_s
        self.min_spacing_s = (2.0 * math.pi / ref.u_dot) if min_spacing_s is None else min_spacing_s
        self.warmup_s = smoothing_d_s if warmup_s is None else warmup_s
        self.weighting = weighting
        self.lag_compensation = lag_compensation
        self.n_d = window_samples(smoothing_d_s, dt_c_s)
        self.n_ddot = window_samples(smoothing_ddot_s, dt_c_s)
        self._fs = np.zeros(_NF)
        self._is = np.zeros(_NI, dtype=np.int64)
        self._buf_d = np.zeros((self.n_d + 1, 4))
        self._buf_dd = np.zeros((self.n_ddot + 1, 4))
        self._fs[_F_LAST_EXEC] = -math.inf
        self._fs[_F_LAST_CMD] = -math.inf
        self.restart()
        self.estimate: DriftEstimate | None = None
        self.executed: list[ManeuverCommand] = []

    # --- state views (the compiled routine's arrays) ------------------------------------------------
    @property
    def _last_t(self) -> float | None:
        return float(self._fs[_F_LAST_T]) if self._is[_I_LAST_T] else None

    @property
    def _restart_t(self) -> float | None:
        """Time of the first sample after the last restart (None before it)."""
        return float(self._fs[_F_RESTART_T]) if self._is[_I_RESTART_T] else None

    @property
    def _last_exec_t(self) -> float:
        return float(self._fs[_F_LAST_EXEC])

    @property
    def _last_cmd_t(self) -> float:
        return float(self._fs[_F_LAST_CMD])

    # --- Controller protocol ---------------------------------------------------------------------
    def notify_executed(self, cmd: ManeuverCommand, t_s: float) -> None:
        """Restart both smoothers (S1..S4 = 0) and start the lockout at ``t_s``."""
        if not math.isfinite(t_s):
            raise InputError(f"t_s: {t_s!r} is outside the allowed range: finite seconds")
        self._fs[_F_LAST_EXEC] = t_s
        self._fs[_F_LAST_CMD] = max(self._last_cmd_t, t_s)
        self.executed.append(cmd)
        self.restart()

    def observe(self, obs: Observation) -> ManeuverCommand | None:
        t, d, sigma = self._checked(obs)
        dddot = self._model_ddot(t)
        res = self._run(np.array([t]), np.array([d]), np.array([sigma]), np.array([dddot]), 0, True)
        if res is None:
            return None
        return res[1]

    def observe_block(self, t_s: FloatArray, obs: FloatArray,
                      smoothed_out: FloatArray | None = None) -> tuple[int, ManeuverCommand] | None:
        """``observe`` of the observations ``obs[i] = (drift_m, drift_sigma_m, a_m, ex, ey, u_rad)`` at ``t_s[i]``
        in order, up to the first that returns a command: ``(i, command)``, or None when none did (all taken).
        The state afterwards is the one-by-one calls' (``estimate`` that of the last observation taken).
        ``smoothed_out[i]`` (if given) receives the smoothed D after observation i (``estimate.d_bar_m``) for
        the observations taken. Invalid input is handed to ``observe`` one by one (its error at its place)."""
        t = np.ascontiguousarray(t_s, dtype=float)
        m = t.size
        if m == 0:
            return None
        d = np.ascontiguousarray(obs[:, 0], dtype=float)
        sig = np.ascontiguousarray(obs[:, 1], dtype=float)
        dddot = self._model_ddot_many(t)
        last = self._last_t
        ok = (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0) and (last is None or t[0] > last)
              and np.all(np.isfinite(d)) and np.all(np.isfinite(sig)) and np.all(sig >= 0.0)
              and (self.weighting != "inverse_variance" or np.all(sig > 0.0))
              and dddot is not None)
        if not ok or dddot is None:
            for i in range(m):  # the scalar path raises the error at its observation
                o = obs[i]
                cmd = self.observe(Observation(float(t[i]), float(o[0]), float(o[1]), float(o[2]), float(o[3]),
                                               float(o[4]), float(o[5])))
                if smoothed_out is not None and self.estimate is not None:
                    smoothed_out[i] = self.estimate.d_bar_m
                if cmd is not None:
                    return i, cmd
            return None
        return self._run(t, d, sig, dddot, 0, True, smoothed_out)

    # --- internals -------------------------------------------------------------------------------
    def _run(self, t: FloatArray, d: FloatArray, sig: FloatArray, dddot: FloatArray, i0: int, triggers: bool,
             smoothed_out: FloatArray | None = None) -> tuple[int, ManeuverCommand] | None:
        out = np.empty((t.size, _NOUT))
        while True:
            i = int(_front_end(t, d, sig, dddot, i0, self.weighting == "inverse_variance", self.lag_compensation,
                               self.n_d, self.n_ddot, float(self.n_sigma), float(self.d_max_m), float(self.dt_c_s),
                               float(self.warmup_s), float(self.lockout_s), float(self.min_spacing_s), triggers,
                               self._fs, self._is, self._buf_d, self._buf_dd, out))
            j = t.size - 1 if i < 0 else i
            if smoothed_out is not None:
                smoothed_out[i0:j + 1] = out[i0:j + 1, 0]
            est = self._estimate(float(t[j]), out[j])
            if i < 0:
                return None
            threshold = float(out[i, 7])
            if est.d_bar_m > threshold:
                why = f"Eq 6: Dbar {est.d_bar_m:.1f} m > Dmax - n sigma {threshold:.1f} m"
            else:
                why = (f"Eq 7: Dbar(t+{self.dt_c_s:g} s) by Eq 5 {est.predicted_next_m:.1f} m > Dmax - n sigma "
                       f"{threshold:.1f} m (Dbar {est.d_bar_m:.1f} m)")
            cmd = self._command(est.t_s, est, why)
            if cmd is not None:
                self._fs[_F_LAST_CMD] = est.t_s
                return i, cmd
            i0 = i + 1
            if i0 >= t.size:
                return None

    def _estimate(self, t: float, row: FloatArray) -> DriftEstimate:
        r = row.tolist()
        self.estimate = DriftEstimate(t, r[0], r[1], r[2], r[3], r[4], int(r[5]), int(r[6]))
        return self.estimate

    def restart(self) -> None:
        """Restart both smoothers (S1 = S2 = S3 = S4 = 0, k = 0); D-dot needs two new D samples."""
        fs, ist = self._fs, self._is
        for fo, io in ((_F_D, _I_D), (_F_DD, _I_DD)):
            fs[fo:fo + 4] = 0.0
            fs[fo + 4:fo + 8] = math.nan
            ist[io:io + 5] = 0
        ist[_I_PREV] = 0
        ist[_I_RESTART_T] = 0

    def _checked(self, obs: Observation) -> tuple[float, float, float]:
        t = float(obs.t_s)
        if not math.isfinite(t):
            raise InputError(f"obs.t_s: {obs.t_s!r} is outside the allowed range: finite seconds")
        last = self._last_t
        if last is not None and t <= last:
            raise InputError(f"obs.t_s: {t!r} s is outside the allowed range: > the previous observation "
                             f"time {last!r} s (observations must be in increasing time)")
        if not math.isfinite(obs.drift_m):
            raise InputError(f"obs.drift_m: {obs.drift_m!r} is outside the allowed range: finite metres")
        sigma = float(obs.drift_sigma_m)
        if not (math.isfinite(sigma) and sigma >= 0.0):
            raise InputError(f"obs.drift_sigma_m: {sigma!r} is outside the allowed range: finite, >= 0 m")
        if self.weighting == "inverse_variance" and sigma <= 0.0:
            raise InputError(f"obs.drift_sigma_m: {sigma!r} is outside the allowed range: > 0 m "
                             "(needed for inverse-variance weights w = 1/sigma^2)")
        return t, float(obs.drift_m), sigma

    def _model_ddot(self, t_s: float) -> float:
        if self.ddot is None:
            return 0.0
        v = float(self.ddot.ddot_mps2(t_s))
        if not math.isfinite(v):
            raise InputError(f"ddot_mps2({t_s:g}): {v!r} is outside the allowed range: finite m/s^2")
        return v

    def _model_ddot_many(self, t: FloatArray) -> FloatArray | None:
        """The model D-ddot at each time (None if one is not finite: the scalar path names it)."""
        if self.ddot is None:
            return np.zeros(t.size)
        if type(self.ddot) is TabulatedDdot:  # its scalar path is numpy.interp bit for bit
            v = np.interp(t, self.ddot.t_s, self.ddot.values)
        else:
            v = np.array([float(self.ddot.ddot_mps2(x)) for x in t.tolist()])
        return v if bool(np.all(np.isfinite(v))) else None

    def _smooth(self, obs: Observation) -> DriftEstimate:
        """Eqs 2-4 for one observation (no triggers); the estimate after it."""
        t, d, sigma = self._checked(obs)
        dddot = self._model_ddot(t)
        self._run(np.array([t]), np.array([d]), np.array([sigma]), np.array([dddot]), 0, False)
        assert self.estimate is not None
        return self.estimate

    @abstractmethod
    def _command(self, t_s: float, est: DriftEstimate, why: str) -> ManeuverCommand | None:
        """The command for a triggered maneuver, or None to skip it."""


class GalskiController(SmoothedTriggerController):
    """Variable-amplitude autonomous control (Galski & Orlando, Eqs 2-13)."""

    def __init__(self, settings: GalskiSettings, ref: ReferenceOrbit, ddot: DdotModel) -> None:
        self.settings = settings
        self.name = "galski"
        super().__init__(ref, ddot, settings.d_max_m, settings.smoothing_d_s, settings.smoothing_ddot_s,
                         settings.dt_c_s, settings.n_sigma, settings.lockout_s, settings.min_spacing_s,
                         settings.warmup_s, settings.weighting, settings.lag_compensation)

    def _command(self, t_s: float, est: DriftEstimate, why: str) -> ManeuverCommand | None:
        s = self.settings
        if s.ddot_mode == "arc" and self.ddot is not None:
            ddot_plus = arc_target_drift_rate_mps(est.d_bar_m, s.d_min_m, self.ddot, t_s)  # Eq 12 generalised
        else:
            ddot_plus = target_drift_rate_mps(est.d_bar_m, est.d_ddot_mps2, s.d_min_m)  # Eq 12
        da = delta_a_for_drift_rate_change_m(ddot_plus, est.d_dot_bar_mps, self.ref)  # Eq 13
        if not (math.isfinite(da) and da > 0.0):
            return None  # only positive corrections (section 2)
        cap = ""
        if s.max_delta_a_m is not None and da > s.max_delta_a_m:
            cap = f"; capped from {da:.2f} m to max_delta_a_m"
            da = s.max_delta_a_m
        day = SECONDS_PER_DAY
        reason = (f"{why}; Eqs 12-13: Ddot- {est.d_dot_bar_mps * day:.2f} -> Ddot+ {ddot_plus * day:.2f} m/day "
                  f"with Dddot {est.d_ddot_mps2 * day * day:.3f} m/day^2, Dmin {s.d_min_m:.1f} m, "
                  f"Delta a {da:.3f} m{cap}")
        return ManeuverCommand(t_s=t_s, delta_a_m=da, reason=reason)


class ConstantAmplitudeController(SmoothedTriggerController):
    """Constant-amplitude law (ref [1] of Galski & Orlando): same smoothing and triggers (Eqs 2-7),
    a fixed Delta a per maneuver. Without a DdotModel, Eq 7's prediction uses D-ddot = 0."""

    def __init__(self, step_m: float, d_max_m: float, smoothing_d_s: float, smoothing_ddot_s: float,
                 ref: ReferenceOrbit, ddot: DdotModel | None = None, *, dt_c_s: float = 180.0,
                 n_sigma: float = 0.0, lockout_s: float = 0.0, min_spacing_s: float | None = None,
                 warmup_s: float | None = None, weighting: Weighting = "unit",
                 lag_compensation: bool = False) -> None:
        self.settings = ConstantAmplitudeSettings(step_m, d_max_m, smoothing_d_s, smoothing_ddot_s, dt_c_s,
                                                  n_sigma, lockout_s, min_spacing_s, warmup_s, weighting,
                                                  lag_compensation)
        self.name = f"constant-amplitude-{step_m:g}m"
        super().__init__(ref, ddot, d_max_m, smoothing_d_s, smoothing_ddot_s, dt_c_s, n_sigma, lockout_s,
                         min_spacing_s, warmup_s, weighting, lag_compensation)

    @classmethod
    def from_settings(cls, settings: ConstantAmplitudeSettings, ref: ReferenceOrbit,
                      ddot: DdotModel | None = None) -> ConstantAmplitudeController:
        s = settings
        return cls(s.step_m, s.d_max_m, s.smoothing_d_s, s.smoothing_ddot_s, ref, ddot, dt_c_s=s.dt_c_s,
                   n_sigma=s.n_sigma, lockout_s=s.lockout_s, min_spacing_s=s.min_spacing_s,
                   warmup_s=s.warmup_s, weighting=s.weighting, lag_compensation=s.lag_compensation)

    def _command(self, t_s: float, est: DriftEstimate, why: str) -> ManeuverCommand | None:
        # The law of ref [1] is not in the seeds. Eq 6 alone fires once per orbit for as long as
        # Dbar stays above D_max -- after the track has turned back too -- and winds up into a
        # limit cycle of several km (measured: D down to -12.5 km in a year at +-100 m). A step is
        # therefore only taken until the track returns into the band at least at the D-dot change
        # of one step (Eq 13 inverse).
        step = self.settings.step_m
        return_rate = -delta_d_dot_for_delta_a_mps(step, self.ref)
        if not (est.d_dot_bar_mps > -return_rate):
            return None
        return ManeuverCommand(t_s=t_s, delta_a_m=step, reason=f"{why}; constant amplitude Delta a {step:g} m")
