"""Initial states as operators have them (issue 17): a TLE and a CCSDS OPM give the same plan as the equivalent
Cartesian EME2000 state. The conversions themselves are checked against Vallado in
tests/models/test_initial_state*.py (TEME -> J2000, Vallado 4th ed. Example 3-15; SGP4 against Vallado et al.
2006); here the plan path must carry them unchanged."""

from __future__ import annotations

import pytest

from analytics.plan_path import run_strategy
from analytics.registry import default_registry
from analytics.schema import PlanRequest
from api.opm import plan_to_opm
from api.service import plan_local
from models.initial_state import _tle_checksum, state_from_tle

BASE = {"horizon_days": 20.0, "strategy": "nlp", "deadband": {"min_m": -1000.0, "max_m": 1000.0},
        "solar_profile": {"kind": "preset", "name": "moderate"}, "rehearsal": {"enabled": False},
        "truth_targeting": False}


def _plan(state: dict[str, object]) -> object:
    reg = default_registry()
    return run_strategy(reg.strategies["nlp"], None, PlanRequest.model_validate({**BASE, "initial_state": state}))


def _line(body: str) -> str:
    return body + str(_tle_checksum(body + "0"))


def test_opm_state_gives_the_plan_of_its_cartesian_state() -> None:
    ref = plan_local(PlanRequest.model_validate(BASE))
    st = ref.initial_state
    cart = {"kind": "cartesian", "epoch": st.epoch.isoformat(), "position_m": list(st.position_m),
            "velocity_mps": list(st.velocity_mps)}
    opm = {"kind": "opm", "opm": plan_to_opm(ref)}
    a, b = _plan(cart), _plan(opm)
    assert a.initial_state.mean_semi_major_axis_m == pytest.approx(b.initial_state.mean_semi_major_axis_m, abs=0.01)
    assert [m.delta_a_m for m in a.maneuvers] == pytest.approx([m.delta_a_m for m in b.maneuvers], abs=0.05)


def test_tle_state_gives_the_plan_of_its_cartesian_state() -> None:
    ref = plan_local(PlanRequest.model_validate(BASE))
    raan = ref.initial_state.mean_raan_deg
    # a CBERS-like element set on the reference node (2001-01-01 00:00 UTC = day 001.0), n = 14.3462 rev/day
    l1 = _line("1 40336U 14079A   01001.00000000  .00000090  00000-0  45000-4 0  999")
    l2 = _line(f"2 40336  98.5054 {raan:8.4f} 0010000  90.0000 270.0000 14.34615385    1")
    tle = f"{l1}\n{l2}"
    cs = state_from_tle(tle)
    cart = {"kind": "cartesian", "epoch": cs.epoch.isoformat(), "position_m": cs.r_eci_m.tolist(),
            "velocity_mps": cs.v_eci_mps.tolist()}
    a, b = _plan(cart), _plan({"kind": "tle", "tle": tle})
    assert b.initial_state.epoch == a.initial_state.epoch
    assert list(b.initial_state.position_m) == pytest.approx(list(a.initial_state.position_m), abs=1e-6)
    assert [m.delta_a_m for m in a.maneuvers] == pytest.approx([m.delta_a_m for m in b.maneuvers], abs=1e-6)
