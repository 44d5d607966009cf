"""The coupling of a plane change into the ground track (issue 21): a Δi at a node changes the J2 secular rates of
the node and of the mean argument of latitude, so Galski's drift rate Ḋ jumps by ∂Ḋ/∂i Δi
(models.ltdn.drift_rate_change_per_rad, derived in docs/ltdn.md §6).

Outside reference: the Cowell truth (J2..J6 + Sun + Moon), D from its orbit-averaged node and argument of latitude
(Galski Eq 1), with and without the burn; Vallado Eq 6-23 for the burn (a rotation of the velocity by Δi) and the
vis-viva energy for a normal-only impulse (the osculating a rises by a ΔV²/V²).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from analytics.case import build_case
from analytics.ltdn_plan import ltdn_part, out_of_plane_burns
from analytics.outcome import PlanOutcome
from analytics.schema import PlanRequest
from models.constants import MU_EARTH, R_EARTH
from models.drift import drift_rate_change_per_delta_a
from models.elements import nonsingular_arrays
from models.ltdn import drift_rate_change_per_rad, node_rate_sensitivity
from models.propagator import Burn, ForceModel, TruthPropagator, orbit_average
from planner.ltdn_law import out_of_plane_burn, rotation_tangential_mps
from planner.plan import Plan, PlanStatus

DAY = 86400.0
EPOCH = "2001-10-01T00:00:00Z"  # the on-reference LTDN 10.21 min early: the law burns in the first orbits
RATE_TOL = 0.005  # relative: the J3..J6, Sun and Moon terms the secular theory leaves out (measured ≈ 0.1 %)


def _case(band: float | None = None, days: float = 20.0):
    body: dict[str, object] = {"horizon_days": days, "strategy": "kuga", "rehearsal": {"enabled": False},
                               "solar_profile": {"kind": "preset", "name": "moderate"},
                               "initial_state": {"kind": "on_reference", "epoch": EPOCH}}
    if band is not None:
        body["ltdn_band_min"] = band
    req = PlanRequest.model_validate(body)
    return req, build_case(req, with_profile=False)


def _drift_rate_change(sc, burns: list[Burn], days: float = 20.0) -> float:
    """ΔḊ (m/s) the burns make in the truth: slope of D(with) − D(without) from one orbit after the last burn."""
    prop = TruthPropagator(ForceModel(drag="none", third_body=True), sc.satellite, sc.epoch)
    period = 2 * math.pi / sc.ref.u_dot
    t = np.arange(0.0, days * DAY, 60.0)
    d = []
    for bs in ((), tuple(burns)):
        el = nonsingular_arrays(prop.propagate(sc.y0, t, bs)[0])
        d.append(sc.track.drift_m(t, orbit_average(t, el["raan"], period), orbit_average(t, el["u"], period)))
    after = t > max(b.t_s for b in burns) + 1.5 * period
    return float(np.polyfit(t[after], (d[1] - d[0])[after], 1)[0])


@pytest.mark.parametrize(("delta_i_deg", "rotation"), [(0.05, True), (-0.05, True), (0.05, False)])
def test_plane_change_moves_the_truth_drift_rate_by_the_secular_theory(delta_i_deg, rotation):
    """One impulse at the ascending node, no tangential correction: the truth's Ḋ changes by ∂Ḋ/∂i Δi within
    0.5 % (≈ 675 m/day for 0.05° on CBERS). A normal-only impulse also raises a by a ΔV²/V² (energy), which moves
    Ḋ by ∂Ḋ/∂a of it. The node term alone (R ∂Ω̇/∂i Δi) misses the argument of latitude's share by ≈ 8 %: the
    check would fail on it."""
    _, sc = _case()
    ref = sc.ref
    a, v = ref.a_m, math.sqrt(MU_EARTH / ref.a_m)
    b = out_of_plane_burn(math.radians(delta_i_deg), a, sc.satellite.mass_kg, sc.satellite, "ascending")
    dvn = math.copysign(b.dv_impulsive_mps, b.dv_normal_mps)
    t_b = ((-float(sc.mean0.u_rad)) % (2 * math.pi)) / ref.u_dot + 2 * (2 * math.pi / ref.u_dot)
    if rotation:  # Vallado Eq 6-23: |ΔV| = 2V sin(Δi/2), the speed kept
        dv = np.array([0.0, rotation_tangential_mps(b.dv_impulsive_mps, b.delta_i_rad), dvn])
        di, da_energy = math.copysign(2 * math.asin(b.dv_impulsive_mps / (2 * v)), delta_i_deg), 0.0
    else:
        dv = np.array([0.0, 0.0, dvn])
        di, da_energy = math.atan(dvn / v), a * dvn**2 / v**2
    e = float(np.hypot(sc.mean0.ex, sc.mean0.ey))
    predicted = drift_rate_change_per_rad(ref, e) * di + drift_rate_change_per_delta_a(ref) * da_energy
    measured = _drift_rate_change(sc, [Burn(t_b, dv)])
    assert measured == pytest.approx(predicted, rel=RATE_TOL)
    sens = node_rate_sensitivity(a, e, ref.i_rad)
    u_share = R_EARTH * sens.d_u_dot_d_i / ref.revs_per_day * di
    assert abs(predicted - u_share - measured) > 10 * RATE_TOL * abs(measured)


def test_schedule_node_burns_carry_the_tangential_part_that_cancels_the_coupling():
    """The plan's node burns (planner.ltdn_schedule: the Δi split into node burns, each with the tangential Δa_c
    that cancels ∂Ḋ/∂i Δi) leave the truth's Ḋ within 1 % of the coupling an uncompensated plane change of the same
    Δi would make (the residual the in-plane burns are re-targeted against, analytics.ltdn_plan)."""
    req, sc = _case(band=10.21)
    part = ltdn_part(req, PlanOutcome(plan=Plan(strategy="kuga", status=PlanStatus.OPTIMAL, horizon_s=sc.horizon_s),
                                      scenario=sc), sc)
    burns = out_of_plane_burns(part, sc.ref.a_m)
    assert burns and max(b.t_s for b in burns) < DAY
    di = sum(m.delta_i_rad for m in part.schedule.maneuvers)
    coupling = drift_rate_change_per_rad(sc.ref, float(np.hypot(sc.mean0.ex, sc.mean0.ey))) * di
    assert abs(coupling) * DAY > 100.0  # a sizeable step: ≥ 100 m/day uncompensated
    residual = _drift_rate_change(sc, burns)
    assert abs(residual) < 0.01 * abs(coupling), (residual * DAY, coupling * DAY)
