"""Issue 18: the closed loop hands a block of computed-ahead steps to a controller's ``observe_block`` in one call.

Reference: the same run with the controller seen only through the Controller protocol (``observe`` one
observation at a time, planner/controller.py): identical samples, maneuvers, recorded smoothed D and masses.
"""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np

from analytics.closed_loop import SimulationConfig, simulate
from models import spaceweather as sw
from models.reference import design_reference
from models.satellite import preset
from planner.controller import ManeuverCommand, Observation
from planner.ddot import ConstantDdot
from planner.galski import GalskiController, GalskiSettings

DAY = 86400.0  # s
HOUR = 3600.0  # s


class _OneByOne:
    """A controller seen through the protocol only (no observe_block)."""

    def __init__(self, inner: GalskiController) -> None:
        self.inner = inner
        self.name = inner.name
        self.calls = 0

    @property
    def estimate(self):  # the smoothed D the loop records
        return self.inner.estimate

    def observe(self, obs: Observation) -> ManeuverCommand | None:
        self.calls += 1
        return self.inner.observe(obs)

    def notify_executed(self, cmd: ManeuverCommand, t_s: float) -> None:
        self.inner.notify_executed(cmd, t_s)


def test_observe_block_in_the_loop_equals_one_observation_at_a_time() -> None:
    ref = design_reference(14, 9, 26, 10.5)
    epoch = datetime(2001, 1, 1, tzinfo=UTC)
    profile = sw.preset("moderate", epoch, 10)
    cfg = SimulationConfig(days=3.0, deadband_m=40.0, seed=2, magnitude_error_pct=2.0)  # full truth
    s = GalskiSettings(30.0, 20.0, 3 * HOUR, 6 * HOUR, lockout_s=0.5 * DAY)  # short arcs: burns every ~1.5 days
    runs = []
    for wrap in (False, True):
        ctl = GalskiController(s, ref, ConstantDdot(40.0 / DAY**2))
        runs.append(simulate(cfg, _OneByOne(ctl) if wrap else ctl, profile, preset("cbers"), ref, epoch))
    a, b = runs
    assert len(a.maneuvers) >= 2 and a.maneuvers == b.maneuvers
    for name in ("true_drift_m", "est_drift_m", "est_sigma_m"):
        assert np.array_equal(getattr(a.samples, name), getattr(b.samples, name))
    assert np.array_equal(a.series.smoothed_drift_m, b.series.smoothed_drift_m, equal_nan=True)
    assert np.array_equal(a.series.mass_kg, b.series.mass_kg)
    assert np.isfinite(a.series.smoothed_drift_m).sum() > 100
