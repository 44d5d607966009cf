"""D from an orbit-determination state (issue 15): the Earth-fixed longitude of the state's descending node
against the reference grid (models.drift.drift_from_grid_m, IERS UT1 and leap seconds) must agree with Galski's
Eq 1, computed inertially from the same orbit (the on-reference state placed at a requested D by shifting its
argument of latitude, models.truth.initial_state_on_reference). Two independent routes to the same D."""

from __future__ import annotations

import math

import pytest

from analytics.case import build_case
from analytics.schema import PlanRequest
from models.drift import drift_from_grid_m

BASE = {"horizon_days": 5.0, "strategy": "kuga", "deadband": {"min_m": -3900.0, "max_m": 3900.0}}


def _grid_deg() -> float:
    """The grid through the drift-free reference state's own descending node."""
    case = build_case(PlanRequest.model_validate(BASE), with_profile=False)
    d = drift_from_grid_m(case.ref, case.epoch, case.mean0.raan_rad, case.mean0.u_rad, 0.0)
    return math.degrees(d / 6378137.0)


@pytest.mark.parametrize("d_true", [-2500.0, 800.0])
def test_od_state_gets_its_drift_from_the_grid(d_true: float) -> None:
    grid = _grid_deg()
    shifted = build_case(PlanRequest.model_validate({**BASE, "initial_state": {"kind": "on_reference",
                                                                                "drift_m": d_true}}),
                         with_profile=False)
    st = {"kind": "cartesian", "epoch": shifted.epoch.isoformat(), "position_m": shifted.y0[:3].tolist(),
          "velocity_mps": shifted.y0[3:].tolist()}
    ref = {"kind": "repeat", "grid_node_longitude_deg": grid}
    case = build_case(PlanRequest.model_validate({**BASE, "initial_state": st, "reference": ref}), with_profile=False)
    assert case.drift0_m == pytest.approx(d_true, abs=1.0)  # measured: within 0.01 m
    given = build_case(PlanRequest.model_validate({**BASE, "initial_state": {**st, "drift_m": 10.0}, "reference": ref}),
                       with_profile=False)
    assert given.drift0_m == 10.0  # the caller's better along-track estimate overrides
