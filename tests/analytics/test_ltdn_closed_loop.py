"""The closed loop executes the out-of-plane node burns of an LTDN band (issue 21): analytics.closed_loop.simulate's
``node_burns`` hook, driven by analytics.ltdn_plan.closed_loop_with_ltdn.

Outside references: Vallado Eq 6-23 (a plane change by Δi at a node: ΔV = 2V sin(Δi/2)), measured as the truth's
Cartesian inclination (h = r × v, orbit-averaged) and argument of latitude at each burn; the band itself for the
LTDN (the mean Sun of models.ephemeris; on 2001-10-01 the on-reference node is 10.21 min early, the equation of
time, so the law burns in the first orbits); the same closed loop without the node burns for the ground track.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from analytics.case import build_case
from analytics.ltdn_plan import closed_loop_with_ltdn
from analytics.schema import PlanRequest
from models.constants import MU_EARTH
from models.ltdn import drift_rate_change_per_rad

DAY = 86400.0


def _request() -> PlanRequest:
    return PlanRequest.model_validate({
        "horizon_days": 12.0, "strategy": "kuga", "solar_profile": {"kind": "preset", "name": "moderate"},
        "rehearsal": {"enabled": False}, "ltdn_band_min": 10.21,
        "initial_state": {"kind": "on_reference", "epoch": "2001-10-01T00:00:00Z"}})


@pytest.fixture(scope="module")
def runs():
    req = _request()
    return (closed_loop_with_ltdn(req, law="galski", navigation=False),
            closed_loop_with_ltdn(req, law="galski", navigation=False, execute_node_burns=False))


def test_closed_loop_executes_the_node_burns_at_the_nodes_and_holds_the_ltdn(runs):
    """Every planned node burn is executed, within 1° of its node in the truth; the truth's inclination rises by the
    planned Δi (within 0.001°: the Sun and Moon move it by ≈ 0.0003° a day) and the LTDN stays inside ±10.21 min,
    which it leaves without the burns; out-of-plane ΔV and propellant are booked apart from the in-plane ones."""
    with_nodes, without = runs
    s = with_nodes.summary
    planned = [b for m in with_nodes.part.schedule.maneuvers for b in m.burns]
    assert planned and s["out_of_plane_burns"] == len(planned) and s["node_burns_unexecuted"] == 0
    assert s["node_burn_u_error_deg_max"] < 1.0
    di = math.degrees(sum(m.delta_i_rad for m in with_nodes.part.schedule.maneuvers))
    inc = with_nodes.ltdn.inclination_deg
    assert inc[1] - with_nodes.ltdn.initial_inclination_deg == pytest.approx(di, abs=0.001)
    assert s["days_outside_ltdn_band"] == 0.0 and s["ltdn_min_excursion_min"] >= -10.21
    assert without.summary["days_outside_ltdn_band"] > 0.0 and without.summary["out_of_plane_burns"] == 0
    v = math.sqrt(MU_EARTH / build_case(_request(), with_profile=False).ref.a_m)
    assert s["out_of_plane_dv_mps"] == pytest.approx(2 * v * math.sin(math.radians(abs(di)) / 2), rel=0.01)
    assert s["out_of_plane_propellant_kg"] > 0.0
    assert s["in_plane_count"] == without.summary["in_plane_count"]
    assert s["total_dv_mps"] == pytest.approx(s["in_plane_dv_mps"] + s["out_of_plane_dv_mps"])


def test_node_burns_leave_the_ground_track_to_the_in_plane_control(runs):
    """The truth D with the node burns stays within 300 m of the same loop's without them over 12 days, where the
    plane change alone (∂Ḋ/∂i Δi, ≈ 1.2 km/day for 0.086°) would have moved it by ≈ 14 km."""
    with_nodes, without = runs
    di = sum(m.delta_i_rad for m in with_nodes.part.schedule.maneuvers)
    d1 = np.asarray(with_nodes.result.samples.true_drift_m)
    d0 = np.asarray(without.result.samples.true_drift_m)
    ref = build_case(_request(), with_profile=False).ref
    uncompensated = abs(drift_rate_change_per_rad(ref) * di) * 12.0 * DAY
    assert uncompensated > 10e3
    assert float(np.max(np.abs(d1 - d0))) < 300.0
