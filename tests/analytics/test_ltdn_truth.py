"""The truth verification of a plan's out-of-plane part (issue 21): the node burns executed with the in-plane ones
in one Cowell run, the truth's LTDN against the band.

Outside references: Vallado Eq 6-23 (a plane change by Δi at a node costs ΔV = 2V sin(Δi/2), i.e.
Δi = 2 asin(ΔV/(2V))), with Gauss's di/dt = r cos u a_N/h for its sign (+N raises i at the ascending node,
lowers it at the descending one); the truth propagator's Cartesian state (inclination from h = r × v) measures
the change; the band itself judges the LTDN (the mean Sun of models.ephemeris; the epoch 2001-10-01 puts the
on-reference node 10.21 min before its nominal local time, the equation of time of that date, so the LTDN law
burns in the first orbits).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from analytics.case import build_case
from analytics.ltdn_plan import ltdn_part, out_of_plane_burns
from analytics.outcome import PlanOutcome
from analytics.plan_path import run_strategy
from analytics.registry import default_registry
from analytics.schema import PlanRequest
from models.constants import MU_EARTH
from models.elements import nonsingular_arrays
from models.propagator import Burn, ForceModel, TruthPropagator, orbit_average
from planner.ltdn_law import out_of_plane_burn, rotation_tangential_mps
from planner.plan import Plan, PlanStatus

EPOCH = "2001-10-01T00:00:00Z"  # mean LTDN 10.21 min early (the equation of time): at the edge of a ±10.21 min band


def _request(**extra: object) -> PlanRequest:
    body = {"horizon_days": 20.0, "strategy": "nlp", "solar_profile": {"kind": "preset", "name": "moderate"},
            "rehearsal": {"enabled": False}, "ltdn_band_min": 10.21,
            "initial_state": {"kind": "on_reference", "epoch": EPOCH}}
    body.update(extra)
    return PlanRequest.model_validate(body)


@pytest.mark.parametrize("node", ["ascending", "descending"])
@pytest.mark.parametrize("delta_i_deg", [0.05, -0.05])
def test_node_burn_changes_the_truth_inclination_by_the_intended_signed_amount(node, delta_i_deg):
    """One impulse at the node (normal component with the planner's sign, the rotation's tangential part): the
    Cartesian truth's orbit-averaged inclination moves by Δi = 2 asin(ΔV/(2V)) (Vallado Eq 6-23), with Δi's sign
    at both nodes; the node's right ascension does not move (Gauss: dΩ/dt ∝ sin u = 0 at a node)."""
    req = _request()
    sc = build_case(req, with_profile=False)
    prop = TruthPropagator(ForceModel(zonal_degree=2, drag="none", third_body=False), sc.satellite, sc.epoch)
    a = sc.ref.a_m
    period = 2 * math.pi / sc.ref.u_dot
    b = out_of_plane_burn(math.radians(delta_i_deg), a, sc.satellite.mass_kg, sc.satellite, node)
    # the first pass of that node: u0 + u̇ t = 0 (ascending) or π (descending)
    target = 0.0 if node == "ascending" else math.pi
    t_b = ((target - float(sc.mean0.u_rad)) % (2 * math.pi)) / sc.ref.u_dot
    dv = np.array([0.0, rotation_tangential_mps(b.dv_impulsive_mps, b.delta_i_rad),
                   math.copysign(b.dv_impulsive_mps, b.dv_normal_mps)])
    t = np.arange(0.0, t_b + 4 * period, 30.0)
    incs = []
    for burns in ((), (Burn(t_b, dv),)):
        el = nonsingular_arrays(prop.propagate(sc.y0, t, burns)[0])
        incs.append((orbit_average(t, el["i"], period), orbit_average(t, el["raan"], period)))
    after = t > t_b + period
    v = math.sqrt(MU_EARTH / a)
    expected = math.copysign(2 * math.asin(b.dv_impulsive_mps / (2 * v)), delta_i_deg)
    measured = float(np.mean(incs[1][0][after] - incs[0][0][after]))
    assert measured == pytest.approx(expected, rel=0.01)
    # the node does not jump: after the burn ΔΩ is the J2 precession of the new inclination, ∂Ω̇/∂i Δi (t − t_b)
    # with ∂Ω̇/∂i = −Ω̇ tan i (Vallado Eq 9-41, first order), Ω̇ the sun-synchronous rate 360°/365.2422 days
    raan_dot = 2 * math.pi / (365.2422 * 86400.0)
    secular = -raan_dot * math.tan(sc.ref.i_rad) * expected * (t[after] - t_b)
    d_raan = float(np.mean(incs[1][1][after] - incs[0][1][after] - secular))
    assert abs(d_raan) < 0.01 * abs(expected)


def _planned():
    reg = default_registry()
    req = _request()
    outcome = reg.strategies["nlp"](req)
    sc = outcome.scenario
    part = ltdn_part(req, outcome, sc)
    return reg, req, replace(outcome, ltdn=part), part


def test_plan_whose_truth_ltdn_stays_in_band_passes_and_the_truth_run_includes_the_node_burns():
    """The nlp plan's own truth run has only its in-plane burns: the verifier must not reuse it, but run the node
    burns too (their count in the summary); the truth's inclination rises by the planned Δi, and the LTDN stays
    inside ±10.21 min, so the verification passes and the plan block names the truth check."""
    reg, req, outcome, part = _planned()
    mans = part.schedule.maneuvers
    assert mans and mans[0].burns[0].t_s < 86400.0  # the law burns in the first day
    n_node = sum(len(m.burns) for m in mans)
    assert outcome.truth_run is not None and outcome.truth_run.extra_burns == ()  # the strategy's: in-plane only
    ver = reg.verifier(req, outcome)
    s = ver.summary
    assert s["out_of_plane_burns"] == n_node
    assert s["node_burn_u_error_deg_max"] < 1.0  # each burn within 1° of its node in the truth
    # the truth inclination change a day after the epoch (the burns done) against the plan's Δi (Vallado's Δi per
    # burn, summed): within 0.001° (the Sun and Moon move the mean inclination by ≈ 0.0003° in that day)
    planned_di = math.degrees(sum(m.delta_i_rad for m in mans))
    series = s["ltdn_series"]
    i_day1 = float(np.interp(1.0, series["t_days"], series["inclination_deg"]))
    assert i_day1 - s["inclination_initial_deg"] == pytest.approx(planned_di, abs=0.001)
    assert s["ltdn_within_band"] and s["days_outside_ltdn_band"] == 0.0
    assert -10.21 <= s["ltdn_min_excursion_min"] <= s["ltdn_max_excursion_min"] <= 10.21
    assert s["ltdn_max_excursion_min"] > s["ltdn_initial_offset_min"] + 0.2  # the burn turned the LTDN back in
    assert ver.status == "passed", ver.message
    assert len(series["t_days"]) == len(series["offset_min"]) == len(series["inclination_deg"]) > 10
    # through the plan path: the LTDN block says the check was the truth's, and the plan stays usable
    res = run_strategy(reg.strategies["nlp"], reg.verifier, req)
    assert res.ltdn is not None and res.ltdn.check == "truth" and res.ltdn.truth_inside_band is True
    assert res.ltdn.method.startswith("truth")
    assert res.status == "optimal", res.message
    # the in-plane burns were re-targeted in a truth run holding the node burns (analytics.ltdn_plan), and that run
    # is the one verified: D inside the band with the plane change
    nbt = res.provenance["node_burn_targeting"]
    assert nbt["out_of_plane_burns"] == n_node and nbt["truth_time_outside_band_s"] == 0.0
    assert res.verification.summary["days_outside_band"] == 0.0


@pytest.mark.parametrize("fault", ["removed", "mis-signed"])
def test_plan_without_or_with_mis_signed_node_burns_fails_on_the_truth_ltdn(fault):
    """The same plan with its out-of-plane maneuvers removed (the LTDN keeps drifting out through −10.21 min) or
    with the normal ΔV of every node burn reversed (Δi of the wrong sign: the LTDN runs out at ≈ 0.04 min/day)
    fails its truth check on the LTDN, while the in-plane part alone would pass."""
    reg, req, outcome, part = _planned()
    sched = part.schedule
    if fault == "removed":
        bad = replace(sched, maneuvers=())
    else:
        bad = replace(sched, maneuvers=tuple(
            replace(m, burns=tuple(replace(b, dv_rtn_mps=(b.dv_rtn_mps[0], b.dv_rtn_mps[1], -b.dv_rtn_mps[2]))
                                   for b in m.burns)) for m in sched.maneuvers))
    ver = reg.verifier(req, replace(outcome, ltdn=replace(part, schedule=bad)))
    s = ver.summary
    assert ver.status == "failed"
    assert not s["ltdn_within_band"] and s["days_outside_ltdn_band"] > 0.5
    assert s["ltdn_min_excursion_min"] < -10.21
    assert "truth LTDN leaves" in ver.message
    if fault == "mis-signed":  # the inclination falls instead of rising (by most of the planned Δi)
        planned_di = math.degrees(sum(m.delta_i_rad for m in sched.maneuvers))
        assert planned_di > 0.02
        assert s["inclination_final_deg"] < s["inclination_initial_deg"] - 0.8 * planned_di


def test_out_of_plane_burns_are_the_finite_burns_impulse_equivalents():
    """A finite burn of duration τ centred on the node delivers sinc(nτ/2) of its normal ΔV as Δi (planner.ltdn_law):
    the truth's impulse carries the commanded normal ΔV times that factor, which is the impulsive 2V sin(Δi/2)."""
    req = _request(horizon_days=5.0)
    sc = build_case(req, with_profile=False)
    part = ltdn_part(req, PlanOutcome(plan=Plan(strategy="nlp", status=PlanStatus.OPTIMAL, horizon_s=sc.horizon_s),
                                      scenario=sc), sc)
    burns = out_of_plane_burns(part, sc.ref.a_m)
    v = math.sqrt(MU_EARTH / sc.ref.a_m)
    nodes = [b for m in part.schedule.maneuvers for b in m.burns]
    assert len(burns) == len(nodes) > 0
    for eq, nb in zip(burns, nodes, strict=True):
        assert abs(eq.dv_rtn_mps[2]) == pytest.approx(2 * v * math.sin(abs(nb.delta_i_rad) / 2), rel=1e-4)
        assert abs(eq.dv_rtn_mps[2]) < abs(nb.dv_rtn_mps[2])
        assert eq.t_s == nb.t_s and eq.dv_rtn_mps[1] == nb.dv_rtn_mps[1]
