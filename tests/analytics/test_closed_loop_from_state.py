"""Issue 15/17: the closed loop (simulate, rehearsal, galski/constant plans) starts from the caller's state,
not always on the reference. Outside reference: Galski & Orlando Eq 1 defines D as the along-track offset
from the reference track; a state placed 600 m east of the reference at the same mean a starts the truth D
at +600 m and keeps that offset (D'' depends on the semi-major-axis offset only, Kuga 1996 Eq 5), so two
runs 600 m apart stay 600 m apart while no burn is made.
"""

from __future__ import annotations

import numpy as np
import pytest

from analytics.case import build_case
from analytics.scenario import Scenario, run_scenario
from api.schemas import PlanRequest

DAYS = 1.5


def _run(drift_m: float) -> np.ndarray:
    req = PlanRequest.model_validate({"horizon_days": DAYS, "deadband": {"min_m": -3900.0, "max_m": 3900.0},
                                      "initial_state": {"kind": "on_reference", "drift_m": drift_m}})
    case = build_case(req, with_profile=False)
    res = run_scenario(Scenario(law="galski", days=DAYS, deadband_m=3900.0, navigation=False,
                                initial=(case.y0, case.track), epoch=case.epoch))
    assert res.summary["maneuver_count"] == 0  # far inside the band: no burn in 1.5 days
    return np.asarray(res.series.true_drift_m, dtype=float)


def test_closed_loop_starts_at_the_states_drift_and_keeps_the_offset() -> None:
    d0, d600 = _run(0.0), _run(600.0)
    assert abs(d0[0]) < 30.0
    assert d600[0] == pytest.approx(600.0, abs=30.0)
    assert np.max(np.abs((d600 - d0) - 600.0)) < 30.0
