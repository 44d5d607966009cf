"""Issue 18: NlpMpcController.observe_block (the observations before the next decision stored in one go) gives the
same decisions and commands as ``observe`` one observation at a time (the Controller protocol of
planner/controller.py is the reference): the same burn times and sizes to the last bit, the same fit windows."""

from __future__ import annotations

import math

import numpy as np

from models.reference import design_reference
from planner.controller import Observation
from planner.mpc import MpcSettings, NlpMpcController
from planner.prediction import DdotProfile, DriftState, PredictionModel

DAY = 86400.0
REF = design_reference(14, 9, 26, 10.5)
C = 7.4e-9  # m/s², a moderate-activity D'' at CBERS (≈ 55 m/day²)


def run_on_prediction_plant(ctl: NlpMpcController, plant: PredictionModel, days: float, block: int,
                            seed: int) -> list[tuple[float, float]]:
    """A closed loop of ``ctl`` on a prediction-model plant: D with a 2u ripple of 150 m and 20 m noise every 180 s,
    handed over ``block`` observations at a time (1: ``observe``); the commanded (time, Δa) in order."""
    times = np.arange(180.0, days * DAY, 180.0)
    noise = np.random.default_rng(seed).normal(0.0, 20.0, times.size)
    x0 = DriftState(0.0, 0.0, 0.0, REF.ex, REF.ey)
    burns: list[tuple[float, float, float, float]] = []
    i = 0
    while i < times.size:
        tb = times[i:i + block]
        tr = plant.predict(x0, burns, tb)
        u = (REF.u_dot * tb) % (2 * math.pi)
        obs = np.column_stack([tr.d_m + 150.0 * np.sin(2 * u) + noise[i:i + block], np.full(tb.size, 20.0),
                               np.full(tb.size, REF.a_m), tr.ex, tr.ey, u])
        if block == 1:
            o = obs[0]
            c = ctl.observe(Observation(float(tb[0]), *(float(v) for v in o)))
            res = None if c is None else (0, c)
        else:
            res = ctl.observe_block(tb, obs)
        if res is None:
            i += tb.size
            continue
        j, cmd = res
        burns.append((float(tb[j]), cmd.delta_a_m, cmd.delta_ex, cmd.delta_ey))
        ctl.notify_executed(cmd, float(tb[j]))
        i += j + 1
    return [(b[0], b[1]) for b in burns]


def _run(block: int) -> tuple[list[tuple[float, float]], NlpMpcController]:
    t_grid = np.arange(0.0, 40 * DAY, 6 * 3600.0)
    dd = C * (1.0 + 0.3 * np.sin(2 * np.pi * t_grid / (27 * DAY)))
    plant = PredictionModel.from_reference(REF, DdotProfile(t_grid, 1.05 * dd))
    # a short fit window so that the window's front is trimmed many times inside the blocks
    ctl = NlpMpcController(MpcSettings(-100.0, 100.0, replan_interval_s=12 * 3600.0, fit_window_s=1.5 * DAY), REF,
                           DdotProfile(t_grid, dd))
    return run_on_prediction_plant(ctl, plant, 12.0, block, 3), ctl


def test_observe_block_equals_observe_one_by_one() -> None:
    one, c1 = _run(1)
    blk, c2 = _run(700)
    assert len(one) >= 2 and one == blk
    def strip(c: NlpMpcController) -> list[tuple[object, ...]]:  # all but the solve's wall time
        return [(d.t_s, d.d_hat_m, d.d_dot_hat_mps, d.sigma_d_m, d.sigma_d_dot_mps, d.status, d.count,
                 d.first_burn_s, d.first_delta_a_m, d.ddot_ratio) for d in c.decisions]

    assert len(c1.decisions) >= 5 and strip(c1) == strip(c2)
    # the same observations in the fit window (its front trimmed at the same observation)
    assert np.array_equal(c1._ob[c1._n0:c1._n1], c2._ob[c2._n0:c2._n1])
