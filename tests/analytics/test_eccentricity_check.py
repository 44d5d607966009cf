"""Issue 15 item 3: the truth verification checks e against the tolerance as well as D, around the truth's own
frozen point.

Outside reference (the dynamics, not the code that fits it): a frozen eccentricity vector does not move.
The state whose orbit-averaged e sits at models.truth.frozen_point_averaged stays within 1e-5 of it for 60 days
of the J2..J6 truth, while the mean-element theory's J2/J3 frozen point (the reference design) circles about it
at ~1.1e-4, the size of the offset (Cook 1966; Rosborough & Ocampo 1991: odd zonals beyond J3 move the frozen
point).
"""

from __future__ import annotations

import math
from dataclasses import replace
from datetime import UTC, datetime

import numpy as np

from analytics.plan_path import run_strategy
from analytics.registry import default_registry
from api.schemas import PlanRequest
from models.elements import nonsingular_arrays
from models.propagator import ForceModel, TruthPropagator, orbit_average
from models.reference import reference_preset
from models.truth import GRAVITY_ONLY, frozen_point_averaged, initial_state_on_reference

EPOCH = datetime(2001, 1, 1, tzinfo=UTC)


def _e_track(ref, days: float = 60.0) -> tuple[np.ndarray, np.ndarray]:
    ini = initial_state_on_reference(ref, EPOCH)
    prop = TruthPropagator(ForceModel(zonal_degree=6, drag="none", third_body=False), GRAVITY_ONLY, EPOCH)
    t = np.arange(0.0, days * 86400.0, 300.0)
    states, _ = prop.propagate(ini.y0, t)
    el = nonsingular_arrays(states)
    period = 2 * math.pi / ref.u_dot
    return orbit_average(t, el["ex"], period), orbit_average(t, el["ey"], period)


def test_the_fitted_frozen_point_is_frozen_in_the_truth() -> None:
    ref = reference_preset("cbers")
    cx, cy = frozen_point_averaged(ref, EPOCH)
    ex, ey = _e_track(replace(ref, ex=cx, ey=cy))  # averaged e placed at the fitted centre
    assert float(np.max(np.hypot(ex - cx, ey - cy))) < 1e-5
    ex0, ey0 = _e_track(ref)  # the design's frozen point circles about it
    r = np.hypot(ex0 - cx, ey0 - cy)
    assert 0.5e-4 < float(r.min()) and float(r.max()) < 2e-4


def test_a_plan_that_leaves_e_off_the_frozen_point_is_not_passed() -> None:
    # Galski's tangential single burns never correct e: from e = 1.5e-3 at 60 deg the truth check must say so
    reg = default_registry()
    ref = reference_preset("cbers")
    req = PlanRequest.model_validate({
        "strategy": "galski", "horizon_days": 8.0, "deadband": {"min_m": -3900.0, "max_m": 3900.0},
        "initial_state": {"kind": "elements", "epoch": EPOCH.isoformat(), "semi_major_axis_m": ref.a_m + 20.0,
                          "eccentricity": 1.5e-3, "inclination_deg": math.degrees(ref.i_rad),
                          "raan_deg": _raan_deg(ref), "arg_of_perigee_deg": 60.0, "mean_anomaly_deg": 300.0}})
    res = run_strategy(reg.strategies["galski"], reg.verifier, req)
    v = res.verification
    assert v.summary["eccentricity_within_tolerance"] is False
    assert v.status == "failed" and "beyond the tolerance" in v.message
    assert res.status != "optimal"


def _raan_deg(ref) -> float:
    from models.truth import node_raan_for_local_time

    return math.degrees(node_raan_for_local_time(ref, EPOCH))
