"""Kuga's analytic schedule as a closed-loop controller, re-planned after each burn.

At the right boundary (the Galski front end's Eqs 6-7 triggers on the smoothed D), the new offset
is Kuga's optimal offset (Eq 11) -- or the conservative one (Eq 18) when xi, epsilon are given --
for the decay rate the D-ddot forecast predicts at the burn: a_dot = D_ddot / (dD_dot/d delta a).
(averaged over the cycle it predicts: Eq 12's "mean decay rate between the maneuvers").
The command is the difference between that offset and the current one, read off the smoothed
D-dot: delta a_now = D_dot / (dD_dot/d delta a). Unlike Galski's Eq 12, Kuga assumes the burn
happens exactly on the boundary; the next burn then falls Delta t (Eq 12) later.
"""

from __future__ import annotations

import math

import numpy as np

from models.drift import drift_rate_change_per_delta_a
from models.reference import ReferenceOrbit
from planner import kuga
from planner.controller import ManeuverCommand
from planner.ddot import DdotModel
from planner.galski import DriftEstimate, SmoothedTriggerController


class KugaController(SmoothedTriggerController):
    def __init__(self, ref: ReferenceOrbit, ddot: DdotModel, d_min_m: float, d_max_m: float,
                 smoothing_d_s: float, smoothing_ddot_s: float, *, xi: float = 0.0, epsilon_m: float = 0.0,
                 dt_c_s: float = 180.0, lockout_s: float = 86400.0) -> None:
        super().__init__(ref, ddot, d_max_m, smoothing_d_s, smoothing_ddot_s, dt_c_s, 0.0, lockout_s, None,
                         None, "unit", False)
        self.name = "kuga"
        self.d_min_m = d_min_m
        self.xi = xi
        self.epsilon_m = epsilon_m
        self._gain = drift_rate_change_per_delta_a(ref)  # dD_dot / d(delta a), 1/s (< 0)

    def _mean_decay_mps(self, t_s: float, band: float, now_mps2: float) -> float:
        """Eq 12's 'mean decay rate of a between the maneuvers': the forecast D-ddot averaged over
        the cycle it predicts (fixed point: cycle from the mean, mean over the cycle)."""
        ddot = now_mps2
        if self.ddot is None:
            return ddot / self._gain
        for _ in range(4):
            cycle = kuga.optimal(ddot / self._gain, band, self.ref.a_m).interval_s
            grid = t_s + np.linspace(0.0, cycle, 49)
            ddot = float(np.mean([max(self.ddot.ddot_mps2(float(t)), 1e-12) for t in grid]))
        return ddot / self._gain

    def _command(self, t_s: float, est: DriftEstimate, why: str) -> ManeuverCommand | None:
        if not (math.isfinite(est.d_ddot_mps2) and est.d_ddot_mps2 > 0):
            return None
        band = self.d_max_m - self.d_min_m
        decay = self._mean_decay_mps(t_s, band, est.d_ddot_mps2)  # m/s, < 0 under drag
        if self.xi > 0 or self.epsilon_m > 0:
            law = kuga.conservative(decay, band, self.xi, self.epsilon_m, self.ref.a_m)
            target, eq = law.offset_m, "Eq 18"
        else:
            opt = kuga.optimal(decay, band, self.ref.a_m)
            target, eq = opt.offset_m, "Eq 11"
        current = est.d_dot_bar_mps / self._gain
        da = target - current
        if not (math.isfinite(da) and da > 0):
            return None
        return ManeuverCommand(t_s=t_s, delta_a_m=da, reason=(
            f"{why}; Kuga {eq}: offset {target:.2f} m for a_dot {decay * 86400:.3f} m/day, "
            f"current offset {current:.2f} m, Delta a {da:.3f} m"))
