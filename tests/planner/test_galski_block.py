"""Issue 18: the Galski front end (Eqs 2-7) compiled and taking a block of observations at once.

Outside reference: the paper's Eqs 2-3 as :class:`planner.galski.WeightedMovingAverage` evaluates them (itself
checked against a literal evaluation of the equations in test_galski.py), Eq 4, Eq 5 and the Eq 6-7 triggers with
the rate limits of section 2, written out below one observation at a time in plain Python (the controller's code
before it was compiled). The compiled controller must give the same estimates and commands to the last bit, one
observation at a time and in blocks of any size, through restarts (executed commands).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.reference import design_reference
from planner.controller import ManeuverCommand, Observation
from planner.ddot import ConstantDdot, TabulatedDdot
from planner.galski import (
    GalskiController,
    GalskiSettings,
    WeightedMovingAverage,
    delta_a_for_drift_rate_change_m,
    predict_drift_m,
    target_drift_rate_mps,
)
from planner.kuga_control import KugaController

DAY = 86400.0  # s
HOUR = 3600.0  # s
DT_C = 180.0  # s, Galski sec. 3


class _Reference:
    """Galski & Orlando's front end and variable-amplitude law, one observation at a time (plain Python)."""

    def __init__(self, s: GalskiSettings, ref, ddot) -> None:
        self.s, self.ref, self.ddot = s, ref, ddot
        self.d = WeightedMovingAverage(s.n_d)
        self.dd = WeightedMovingAverage(s.n_ddot)
        self.prev = None
        self.restart_t = None
        self.last_exec = -math.inf
        self.last_cmd = -math.inf
        self.warmup = s.smoothing_d_s if s.warmup_s is None else s.warmup_s
        self.spacing = 2.0 * math.pi / ref.u_dot if s.min_spacing_s is None else s.min_spacing_s
        self.estimate: tuple[float, ...] = ()

    def notify_executed(self, t: float) -> None:
        self.last_exec = t
        self.last_cmd = max(self.last_cmd, t)
        self.d.reset()
        self.dd.reset()
        self.prev = None
        self.restart_t = None

    def observe(self, t: float, d: float, sigma: float) -> float | None:
        s = self.s
        w = 1.0 / (sigma * sigma) if s.weighting == "inverse_variance" else 1.0
        if self.restart_t is None:
            self.restart_t = t
        d_bar = self.d.update(t, d, w, sigma)  # Eqs 2-3
        t_bar = self.d.mean_time_s
        if self.prev is not None:  # Eq 4 smoothed by Eqs 2-3
            tp, dp, tbp = self.prev
            self.dd.update(0.5 * (t_bar + tbp), (d_bar - dp) / (t - tp))
        self.prev = (t, d_bar, t_bar)
        dddot = float(self.ddot.ddot_mps2(t))
        d_est, ddot_est = d_bar, self.dd.value if self.dd.k else math.nan
        if s.lag_compensation and self.dd.k:
            ddot_est = ddot_est + dddot * (t - self.dd.mean_time_s)
            tau = t - t_bar
            d_est = d_bar + ddot_est * tau - 0.5 * dddot * tau * tau
        pred = predict_drift_m(d_est, ddot_est, dddot, s.dt_c_s) if self.dd.k else math.nan  # Eq 5
        self.estimate = (d_est, ddot_est, dddot, self.d.sigma, pred, self.d.k, self.dd.k)
        if (self.dd.k < 1 or t - self.restart_t < self.warmup - 1e-9 or t - self.last_exec < s.lockout_s
                or not t - self.last_cmd >= self.spacing):
            return None
        thr = s.d_max_m - s.n_sigma * self.d.sigma
        if not (d_est > thr or pred > thr):  # Eqs 6-7
            return None
        da = delta_a_for_drift_rate_change_m(target_drift_rate_mps(d_est, dddot, s.d_min_m), ddot_est, self.ref)
        if not (math.isfinite(da) and da > 0.0):
            return None
        self.last_cmd = t
        return da


def _stream(seed: int, days: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A drift history like the closed loop's: parabolas with a ripple at twice the orbital rate and noise."""
    rng = np.random.default_rng(seed)
    t = DT_C * np.arange(1, int(days * DAY / DT_C))
    d = -3000.0 + 900.0 * t / DAY + 4.0 * (t / DAY) ** 2
    d = d + 200.0 * np.sin(2 * math.pi * t / 2950.0) + rng.normal(0.0, 30.0, t.size)
    sig = rng.uniform(5.0, 40.0, t.size)
    return t, d, sig


def _executed_run(ctl, ref_ctl, t, d, sig, block: int):
    """Feed both controllers (the compiled one in blocks of ``block``), executing every command; after a command
    the drift is lowered by the commanded change of D-dot's effect (a crude plant: the test is of equality)."""
    got, want = [], []
    obs = np.column_stack([d, sig, np.zeros((t.size, 4))])
    shift = np.zeros(t.size)
    i = 0
    while i < t.size:
        j = min(t.size, i + block)
        dd = d + shift
        if block == 1:
            c = ctl.observe(Observation(float(t[i]), float(dd[i]), float(sig[i]), 0.0, 0.0, 0.0, 0.0))
            res = None if c is None else (0, c)
        else:
            res = ctl.observe_block(t[i:j], np.column_stack([dd[i:j], obs[i:j, 1:]]))
        n_taken = (j - i) if res is None else res[0] + 1
        for q in range(i, i + n_taken):
            da = ref_ctl.observe(float(t[q]), float(dd[q]), float(sig[q]))
            if da is not None:
                want.append((q, da))
                ref_ctl.notify_executed(float(t[q]))
        e = ctl.estimate
        assert (e.d_bar_m, e.d_dot_bar_mps, e.d_ddot_mps2, e.sigma_m, e.predicted_next_m, e.n_d_samples,
                e.n_ddot_samples) == pytest.approx(ref_ctl.estimate, rel=0, abs=0, nan_ok=True)
        if res is not None:
            q = i + res[0]
            got.append((q, res[1].delta_a_m))
            ctl.notify_executed(res[1], float(t[q]))
            shift[q + 1:] -= 2.0 * res[1].delta_a_m * (t[q + 1:] - t[q]) / DAY  # the track turns back
        i += n_taken
    return got, want


@pytest.mark.parametrize("block", [1, 7, 960])
@pytest.mark.parametrize("weighting,lag", [("unit", False), ("inverse_variance", True)])
def test_compiled_front_end_equals_the_python_equations_bit_for_bit(block, weighting, lag):
    ref = design_reference(14, 9, 26, 10.5)
    s = GalskiSettings(1500.0, -1500.0, 3 * HOUR, 6 * HOUR, weighting=weighting, lag_compensation=lag)
    tab = TabulatedDdot(ConstantDdot(40.0 / DAY**2), 0.0, 12 * DAY)
    t, d, sig = _stream(3, 12.0)
    got, want = _executed_run(GalskiController(s, ref, tab), _Reference(s, ref, tab), t, d, sig, block)
    assert len(want) >= 3  # several commands and restarts in the run
    assert got == want  # the same steps and the same Delta a, to the last bit


def test_observe_block_reports_bad_input_at_its_observation():
    ref = design_reference(14, 9, 26, 10.5)
    ctl = GalskiController(GalskiSettings(1000.0, -1000.0, 3 * HOUR, 6 * HOUR), ref, ConstantDdot(1e-9))
    t = DT_C * np.arange(1, 6, dtype=float)
    obs = np.zeros((5, 6))
    obs[3, 0] = math.nan
    with pytest.raises(Exception, match=r"obs.drift_m: nan"):
        ctl.observe_block(t, obs)
    assert ctl.estimate is not None and ctl.estimate.n_d_samples == 3  # the three before it were taken


def test_kuga_controller_takes_blocks_like_single_observations():
    """The shared front end under another law (Kuga Eq 11 at the Eq 6-7 triggers): same commands either way."""
    ref = design_reference(14, 9, 26, 10.5)
    ddot = ConstantDdot(40.0 / DAY**2)
    t, d, sig = _stream(5, 8.0)
    obs = np.column_stack([d, sig, np.zeros((t.size, 4))])
    one = KugaController(ref, ddot, -1500.0, 1500.0, 3 * HOUR, 6 * HOUR)
    blk = KugaController(ref, ddot, -1500.0, 1500.0, 3 * HOUR, 6 * HOUR)
    a: list[tuple[int, ManeuverCommand]] = []
    for i in range(t.size):
        c = one.observe(Observation(float(t[i]), float(d[i]), float(sig[i]), 0.0, 0.0, 0.0, 0.0))
        if c is not None:
            a.append((i, c))
            one.notify_executed(c, float(t[i]))
    b: list[tuple[int, ManeuverCommand]] = []
    i = 0
    while i < t.size:
        res = blk.observe_block(t[i:i + 500], obs[i:i + 500])
        if res is None:
            i += 500
            continue
        b.append((i + res[0], res[1]))
        blk.notify_executed(res[1], float(t[i + res[0]]))
        i += res[0] + 1
    assert a and a == b
