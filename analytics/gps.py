"""Coarse GPS geometric navigation fixes (Galski & Orlando, section 2 "GPS Navigation Solution").

A fix is the true position and velocity plus

* white noise, ``sigma_pos_m`` per axis (default 100 m) and ``sigma_vel_mps`` per axis (1 m/s): the
  pre-Selective-Availability levels the paper uses;
* systematic position steps: a constant offset switched on at a random time and held for a
  duration uniform in ``[bias_min_s, bias_max_s]`` (default 1..15 min), modelling a change of the
  set of visible GPS satellites. Steps do not overlap: after a step ends, the next one starts after
  an exponentially distributed gap of mean ``3600 / bias_rate_per_h`` s (a Poisson process in the
  step-free time). Each step vector is isotropic Gaussian with RMS magnitude ``bias_step_m``
  (per-axis sigma ``bias_step_m / sqrt(3)``).

Frame: whatever frame the true states are in (ECI here). Randomness comes only from the
``numpy.random.Generator`` objects handed in (no global RNG): one stream for the white noise, one for
the step schedule, so a run is reproducible for a seed.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from models.errors import InputError

__all__ = ["GpsFix", "GpsReceiver", "GpsSettings"]

_NOISE_CHUNK = 4096  # fixes of white noise drawn at a time

_LIMITS = {  # field: (low, high, unit) inclusive
    "sigma_pos_m": (0.0, 1.0e4, "m"),
    "sigma_vel_mps": (0.0, 100.0, "m/s"),
    "bias_step_m": (0.0, 1.0e4, "m"),
    "bias_rate_per_h": (0.0, 60.0, "1/h"),
    "bias_min_s": (1.0, 86400.0, "s"),
    "bias_max_s": (1.0, 86400.0, "s"),
    "interval_s": (0.1, 3600.0, "s"),
}


@dataclass(frozen=True)
class GpsSettings:
    """Error model of the GPS geometric solution (all 1-sigma, per axis)."""

    sigma_pos_m: float = 100.0
    sigma_vel_mps: float = 1.0
    bias_step_m: float = 100.0  # RMS magnitude of one systematic step
    bias_rate_per_h: float = 2.0  # step onsets per hour of step-free time
    bias_min_s: float = 60.0
    bias_max_s: float = 900.0
    interval_s: float = 9.0  # receiver output interval (the paper: one fix every 9 s)

    def __post_init__(self) -> None:
        for name, (lo, hi, unit) in _LIMITS.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
                raise InputError(f"gps.{name}: {v!r} is outside the allowed range {lo:g}..{hi:g} {unit}")
        if self.bias_min_s > self.bias_max_s:
            raise InputError(f"gps.bias_min_s: {self.bias_min_s:g} s exceeds gps.bias_max_s = "
                             f"{self.bias_max_s:g} s; allowed range 1..{self.bias_max_s:g} s")
        if (self.bias_step_m > 0.0) != (self.bias_rate_per_h > 0.0):
            raise InputError(
                f"gps.bias_step_m = {self.bias_step_m:g} m and gps.bias_rate_per_h = {self.bias_rate_per_h:g}/h "
                "are inconsistent: both must be > 0 (steps on) or both 0 (steps off)")

    @property
    def has_bias(self) -> bool:
        return self.bias_step_m > 0.0

    @property
    def mean_step_duration_s(self) -> float:
        return 0.5 * (self.bias_min_s + self.bias_max_s)

    @property
    def duty_cycle(self) -> float:
        """Long-run fraction of time a systematic step is active."""
        if not self.has_bias:
            return 0.0
        gap = 3600.0 / self.bias_rate_per_h
        return self.mean_step_duration_s / (self.mean_step_duration_s + gap)

    def to_dict(self) -> dict[str, float]:
        return {name: float(getattr(self, name)) for name in _LIMITS}


@dataclass(frozen=True)
class GpsFix:
    t_s: float
    r_m: np.ndarray  # (3,) measured position
    v_mps: np.ndarray  # (3,) measured velocity
    bias_m: np.ndarray  # (3,) systematic part of the position error (truth, for diagnostics)


class GpsReceiver:
    """Generates fixes from true states. Queries must come in non-decreasing time for speed (the
    step schedule is generated lazily forwards; any time >= 0 is answered correctly)."""

    def __init__(self, settings: GpsSettings, noise_rng: np.random.Generator,
                 bias_rng: np.random.Generator) -> None:
        self.settings = settings
        self._noise = noise_rng
        self._bias_rng = bias_rng
        self._starts: list[float] = []
        self._ends: list[float] = []
        self._vecs: list[np.ndarray] = []
        self._horizon = 0.0  # schedule is complete on [0, _horizon)
        self._zero = np.zeros(3)
        self._axis_sigma = settings.bias_step_m / math.sqrt(3.0)
        # white noise drawn ahead in chunks (the same numbers in the same order as one draw per fix), so that
        # fixes can be computed ahead and taken back (``positions(consume=False)``, ``consume``)
        self._buf = np.empty((0, 6))
        self._pos = 0
        self._arrays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # the step schedule as arrays

    def _peek_noise(self, n: int) -> np.ndarray:
        if self._buf.shape[0] - self._pos < n:
            fresh = self._noise.standard_normal((max(n, _NOISE_CHUNK), 6))
            self._buf = np.concatenate((self._buf[self._pos:], fresh))
            self._pos = 0
        return self._buf[self._pos:self._pos + n]

    def consume(self, n: int) -> None:
        """Mark the next ``n`` fixes' noise as used (after ``positions(..., consume=False)``)."""
        self._peek_noise(n)
        self._pos += n

    def _extend(self, t: float) -> None:
        s = self.settings
        gap_mean = 3600.0 / s.bias_rate_per_h
        while self._horizon <= t:
            start = self._horizon + float(self._bias_rng.exponential(gap_mean))
            dur = float(self._bias_rng.uniform(s.bias_min_s, s.bias_max_s))
            self._starts.append(start)
            self._ends.append(start + dur)
            self._vecs.append(self._bias_rng.normal(0.0, self._axis_sigma, 3))
            self._horizon = start + dur

    def bias_at(self, t_s: float) -> np.ndarray:
        """Systematic position error (m) at ``t_s``."""
        if not self.settings.has_bias:
            return self._zero
        if t_s >= self._horizon:
            self._extend(t_s)
        k = bisect.bisect_right(self._starts, t_s) - 1
        if k >= 0 and t_s < self._ends[k]:
            return self._vecs[k]
        return self._zero

    def steps(self, t_end_s: float) -> list[tuple[float, float, np.ndarray]]:
        """The step schedule (start, end, vector) up to ``t_end_s`` (diagnostics, plots)."""
        if self.settings.has_bias:
            self._extend(t_end_s)
        return [(a, b, v.copy()) for a, b, v in zip(self._starts, self._ends, self._vecs, strict=True)
                if a <= t_end_s]

    def fix(self, t_s: float, state: np.ndarray) -> GpsFix:
        """One fix from the true state (6,) at ``t_s``."""
        s = self.settings
        w = self._peek_noise(1)[0].copy()
        self._pos += 1
        b = self.bias_at(t_s)
        return GpsFix(t_s, state[:3] + s.sigma_pos_m * w[:3] + b, state[3:6] + s.sigma_vel_mps * w[3:], b)

    def biases_at(self, t_s: np.ndarray) -> np.ndarray:
        """:meth:`bias_at` at increasing times (n, 3), vectorised."""
        t = np.asarray(t_s, dtype=float)
        if not self.settings.has_bias or t.size == 0:
            return np.zeros((t.size, 3))
        if t[-1] >= self._horizon:
            self._extend(float(t[-1]))
        arrs = self._arrays
        n_have = 0 if arrs is None else arrs[0].size
        if arrs is None or n_have != len(self._starts):  # append the steps generated since (it only grows)
            new = (np.array(self._starts[n_have:]), np.array(self._ends[n_have:]),
                   np.array(self._vecs[n_have:]).reshape(-1, 3))
            if arrs is not None:
                new = (np.concatenate((arrs[0], new[0])), np.concatenate((arrs[1], new[1])),
                       np.concatenate((arrs[2], new[2])))
            arrs = new
            self._arrays = arrs
        starts, ends, vecs = arrs
        k = np.searchsorted(starts, t, side="right") - 1  # bisect_right - 1, as bias_at
        inside = (k >= 0) & (t < ends[np.maximum(k, 0)])
        return np.where(inside[:, None], vecs[np.maximum(k, 0)], 0.0)

    def positions(self, t_s: np.ndarray, states: np.ndarray, consume: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Measured positions (n, 3) and their systematic parts (n, 3) for true states (n, 6). With
        ``consume=False`` the fixes' white noise stays the next to be used (see :meth:`consume`)."""
        n = len(t_s)
        w = self._peek_noise(n)  # same stream layout as ``fix``
        if consume:
            self._pos += n
        if n == 1:
            b = self.bias_at(float(t_s[0]))[None, :]
        else:
            b = self.biases_at(t_s)
        return states[:, :3] + self.settings.sigma_pos_m * w[:, :3] + b, b
