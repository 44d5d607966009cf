"""The out-of-plane part of a plan (``PlanRequest.ltdn_band_min``): LTDN drift of the case's state, the
planner's out-of-plane maneuvers (planner.ltdn_schedule), and the LTDN excursion they give.

Steps: (1) the local-time parabola of the case's mean state (models.ltdn: J2 rates, the truth's Sun and
Moon), its luni-solar rates averaged over the law's own cycle (iterated; capped at 10 years) with the local
time held at the cycle's mean (nominal + B/3 on the side the law spends it); (2) the schedule, planned inside
``B − m``: the margin ``m`` is the largest departure of the long-period luni-solar terms the parabola averages
out (``models.ltdn.periodic_ltdn_excursion_min``, ≈ 0.05-0.07 min for CBERS; at most B/2), which the truth's
LTDN carries beyond the parabola's boundary otherwise; (3) the
check: the piecewise parabola with the maneuvers plus the node-rate term of the in-plane plan's mean
semi-major-axis offsets (``∂Ω̇/∂a δa(t)`` from the strategy's drift prediction, when there is one): the
mean-element model. (4) The truth check (``analytics.verify.open_loop_truth_verifier``): the node burns
(:func:`out_of_plane_burns`) executed with the in-plane burns in one Cowell run, the truth's LTDN from its
orbit-averaged node (:func:`truth_ltdn`) against the band; :func:`with_truth_check` puts its figures into the
plan's LTDN block, whose ``check`` then says ``truth``. (5) Before it, :func:`target_with_node_burns` re-targets a
truth-targeted in-plane plan (nlp, milp) in a truth run that executes the node burns too (the plane change's
drift-rate step, ``models.ltdn.drift_rate_change_per_rad``, is cancelled by the node burns' tangential parts to
≈ 0.5 %; the truth takes up the rest); when that run still leaves the band, the strategy is solved again on the model
identified from it (:func:`_resolve_with_node_burns`). The out-of-plane maneuvers themselves come from the optimal
program (``planner.ltdn_opt``) for nlp / milp and from the law (``planner.ltdn_schedule``) otherwise.
(6) :func:`closed_loop_with_ltdn`: the schedule executed in Galski & Orlando's closed loop
(``analytics.closed_loop.simulate``'s ``node_burns``), both bands judged on the truth. The
plan's LTDN block also carries the out-of-plane bounds (``planner.ltdn_bound``).

Truth execution of a node burn: the truth applies impulses; a finite burn of duration τ centred on the node
delivers ``sinc(nτ/2)`` of its normal ΔV as Δi (planner.ltdn_law), so its impulse equivalent is the commanded
normal component times ``sinc(nτ/2)`` (≥ 0.995 for the 20° arcs of ``split_plane_change``), the tangential
component unchanged (a short tangential arc changes a by its full ΔV to first order).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from analytics.case import Case
from analytics.outcome import LtdnPlan, PlanOutcome
from analytics.schema import LtdnOut, PlanRequest, VerificationOut
from models.constants import MU_EARTH, R_EARTH, SECONDS_PER_DAY
from models.drift import drift_rate_change_per_delta_a
from models.ltdn import MINUTES_PER_RAD, jd_tt, local_time_offset_min, ltdn_drift, ltdn_h, periodic_ltdn_excursion_min
from models.propagator import Burn, ForceModel, TruthPropagator
from planner.ltdn_bound import out_of_plane_bounds
from planner.ltdn_law import conservative_from_drift
from planner.ltdn_opt import plan_out_of_plane
from planner.ltdn_schedule import plan_ltdn

YEAR_S = 365.25 * SECONDS_PER_DAY
MAX_SPAN_S = 10 * YEAR_S
MAX_POINTS = 2000
ANCHOR_S = 86400.0  # s: the burn-free run that anchors the closed loop's averaged Ω and i at t = 0
MAX_MARGIN_FRACTION = 0.5  # the periodic margin takes at most half the band
OPTIMISED_STRATEGIES = ("nlp", "milp")  # their plane changes come from planner.ltdn_opt, the others' from the law


def ltdn_part(req: PlanRequest, outcome: PlanOutcome, sc: Case) -> LtdnPlan:
    band = req.ltdn_band_min
    if band is None:
        raise ValueError("ltdn_part: the request has no ltdn_band_min")
    xi = req.ltdn_drift_uncertainty
    prop = TruthPropagator(ForceModel(drag="none", third_body=True), sc.satellite, sc.epoch)
    nominal = sc.ref.ltdn_h
    drift = ltdn_drift(prop, sc.mean0, span_s=YEAR_S, hold_ltdn_h=nominal)
    span = YEAR_S
    for _ in range(2):  # the cycle's own span, at its mean local time
        side = -math.copysign(1.0, drift.l2_h_per_s2)  # the law's parabola spends its time on this side
        law = conservative_from_drift(drift, band, xi)
        span = min(MAX_SPAN_S, max(YEAR_S, law.nominal_interval_s))
        drift = ltdn_drift(prop, sc.mean0, span_s=span, hold_ltdn_h=(nominal + side * band / 180.0) % 24.0)
    k = drift.sensitivity.d_raan_dot_d_i * MINUTES_PER_RAD
    offset0 = float(local_time_offset_min(drift.ltdn0_h, nominal))
    bias0 = drift.l1_h_per_s * 60.0 / k
    phase_t, phase = _truth_phase(outcome, sc)
    lo_p, hi_p = periodic_ltdn_excursion_min(drift)
    margin = min(max(-lo_p, hi_p), MAX_MARGIN_FRACTION * band)
    common: dict[str, Any] = dict(
        offset0_min=offset0, bias0_rad=bias0, i_dot_rad_per_s=drift.i_dot_rad_per_s, gain_min_per_s_per_rad=k,
        d_raan_dot_d_i=drift.sensitivity.d_raan_dot_d_i, half_band_min=band - margin, horizon_s=sc.horizon_s,
        a_m=sc.ref.a_m, nodal_day_s=sc.ref.nodal_day_s, u0_rad=float(sc.mean0.u_rad), u_dot_rad_s=float(sc.ref.u_dot),
        mass_kg=sc.satellite.mass_kg, satellite=sc.satellite, xi=xi, revs_per_day=float(sc.ref.revs_per_day),
        d_u_dot_d_i=drift.sensitivity.d_u_dot_d_i, d_raan_dot_d_a=drift.sensitivity.d_raan_dot_d_a,
        i_rad=float(sc.mean0.i_rad), phase_t_s=phase_t, phase_rad=phase)
    program: dict[str, Any] | None = None
    if req.strategy in OPTIMISED_STRATEGIES:  # the optimal planners optimise their plane changes too
        c = req.constraints
        cap = c.out_of_plane_max_delta_i_deg
        sched, sol = plan_out_of_plane(**common, min_spacing_s=c.out_of_plane_min_spacing_days * SECONDS_PER_DAY,
                                       max_delta_i_rad=None if cap is None else math.radians(cap))
        program = {"planner": "planner.ltdn_opt (optimal out-of-plane program)", **sol.to_dict()}
    else:  # the closed-form law (kuga, galski, constant)
        sched = plan_ltdn(**common)
    t = sched.t_s
    offs = sched.offset_min.copy()
    method = ("mean-element model: the local-time parabola of models.ltdn (J2 secular rates; the truth's Sun and "
              "Moon, Gauss-averaged over the law's cycle) with the out-of-plane maneuvers")
    pred = outcome.prediction
    if pred is not None and np.asarray(pred.t_s).size > 1:
        ta = np.asarray(pred.t_s, dtype=float)
        da = np.asarray(pred.mean_a_offset_m, dtype=float)
        if np.all(np.isfinite(da)):
            integral = np.concatenate(([0.0], np.cumsum(0.5 * (da[1:] + da[:-1]) * np.diff(ta))))
            offs += drift.sensitivity.d_raan_dot_d_a * MINUTES_PER_RAD * np.interp(t, ta, integral)
            method += f", plus ∂Ω̇/∂a of the in-plane plan's mean-a offsets ({pred.model})"
    else:
        method += "; the in-plane plan gave no mean-a prediction (its node-rate term is left out)"
    bounds = out_of_plane_bounds(offset0_min=offset0, bias0_rad=bias0, i_dot_rad_per_s=drift.i_dot_rad_per_s,
                                 gain_min_per_s_per_rad=k, half_band_min=band, horizon_s=sc.horizon_s,
                                 a_m=sc.ref.a_m).to_dict()
    bad = np.abs(offs) > band + 1e-6
    dt = np.diff(t)
    outside_days = float(np.sum(dt[bad[1:] | bad[:-1]])) / SECONDS_PER_DAY if t.size > 1 else 0.0
    keep = np.unique(np.round(np.linspace(0, t.size - 1, min(t.size, MAX_POINTS))).astype(int))
    report = LtdnOut(
        half_band_min=band, nominal_ltdn_h=nominal, initial_ltdn_h=drift.ltdn0_h, initial_offset_min=offset0,
        inclination_rate_deg_per_year=drift.i_dot_deg_per_year,
        ltdn_acceleration_min_per_day2=drift.l2_min_per_day2,
        law={**conservative_from_drift(drift, band - margin, xi).to_dict(), "drift": drift.to_dict(),
             "averaged_over_days": span / SECONDS_PER_DAY, "periodic_margin_min": margin,
             "periodic_excursion_min": [lo_p, hi_p], "planning_half_band_min": band - margin,
             "out_of_plane_bounds": bounds,
             "planner": "planner.ltdn_schedule (the conservative law)" if program is None else program["planner"],
             **({"program": program} if program is not None else {})},
        method=method, t_days=(t[keep] / SECONDS_PER_DAY).tolist(), offset_min=offs[keep].tolist(),
        max_excursion_min=float(np.max(np.abs(offs))), days_outside_band=outside_days,
        inside_band=not bool(np.any(bad)), message=sched.message,
    )
    return LtdnPlan(schedule=sched, report=report)


def _truth_phase(outcome: PlanOutcome, sc: Case) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The satellite's phase (mean u less u0 + u̇ t, rad) in the strategy's truth run of its in-plane plan, when
    there is one: from D = R(δΩ + δu/ν), δu − δu0 = ν[(D − D0)/R − (δΩ − δΩ0)], δΩ from the orbit-averaged node
    against the reference's. The node burns are timed on it (a model LTDN 0.75 min off the truth's puts them
    2.7° off the node, and each such burn moves the node: ≈ 900 m of D for a 0.16° change on CBERS)."""
    run = outcome.truth_run
    raan = getattr(run, "raan_rad", None)
    if run is None or raan is None or np.asarray(run.t_s).size < 2:
        return None, None
    t = np.asarray(run.t_s, dtype=float)
    d_raan = np.asarray(raan, dtype=float) - float(raan[0]) - (np.asarray(sc.track.raan_ref(t)) - float(
        sc.track.raan_ref(0.0)))
    d = np.asarray(run.drift_m, dtype=float)
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(d_raan))):
        return None, None
    return t, sc.ref.revs_per_day * ((d - d[0]) / R_EARTH - d_raan)


# --- the in-plane plan re-targeted with the node burns -------------------------------------------------

def target_with_node_burns(req: PlanRequest, outcome: PlanOutcome, sc: Case) -> PlanOutcome:
    """The strategy's truth-targeted in-plane burns re-aimed in a truth run that holds the node burns too.

    A plane change moves the drift rate by ``∂Ḋ/∂i Δi`` (``models.ltdn.drift_rate_change_per_rad``, 2 km/day for
    CBERS's 0.153°); each node burn's tangential part cancels it (planner.ltdn_schedule), which the truth confirms
    to ≈ 0.5 % (≈ −10 m/day after the 0.153° change of the 3-year plan, ≈ 460 m of D): enough to take a plan that
    runs within tens of metres of the band's edges out of it. So when the strategy targeted its burns in the truth
    (nlp, milp: ``outcome.truth_run``), they are targeted again (``analytics.targeting.target_in_truth``, the
    same aim, the plan model's D at each next burn, and the same margin) with the node burns executed at their
    times; the combined truth run becomes the outcome's (the verifier reuses it). Other strategies are returned as
    they are."""
    from analytics.targeting import execute, scaled, target_in_truth
    from models.truth import default_truth

    part, pred, run = outcome.ltdn, outcome.prediction, outcome.truth_run
    oop = out_of_plane_burns(part, sc.ref.a_m)
    ms = sorted(outcome.plan.maneuvers, key=lambda m: m.epoch_s)
    if (not oop or run is None or pred is None or not ms or sc.profile is None or not req.truth_targeting
            or np.asarray(pred.t_s).size < 2):
        return outcome
    wall = time.perf_counter()
    prop = default_truth(sc.satellite, sc.epoch, sc.profile, sc.ref)
    u0 = float(sc.mean0.u_rad)
    ends = np.array([*(m.epoch_s for m in ms[1:]), sc.horizon_s])
    d_next = np.interp(ends, np.asarray(pred.t_s, dtype=float), np.asarray(pred.drift_m, dtype=float))
    prov = outcome.provenance
    rounds = prov.get("truth_targeting", {}).get("rounds", [])
    margin = float(rounds[-1].get("margin_m", 0.0)) if rounds else 0.0
    gain = float(prov.get("initial_drift_state", {}).get("gain_per_s", drift_rate_change_per_delta_a(sc.ref)))
    tg = target_in_truth(prop, sc.y0, sc.track, u0, ms, d_next, sc.horizon_s, sc.band_m, gain, 0.5 * margin,
                         extra_burns=oop)
    scales = list(tg.scales) + [1.0] * (len(ms) - len(tg.scales))
    new_run = execute(prop, sc.y0, sc.track, u0, ms, sc.horizon_s, scales, e0_dev=sc.e0_dev, extra_burns=oop)
    lo, hi = sc.band_m
    dt = float(new_run.t_s[1] - new_run.t_s[0])
    info: dict[str, Any] = {**tg.to_dict(), "out_of_plane_burns": len(oop), "margin_m": margin,
            "truth_min_drift_m": float(new_run.drift_m.min()), "truth_max_drift_m": float(new_run.drift_m.max()),
            "truth_time_outside_band_s": float(np.sum((new_run.drift_m < lo) | (new_run.drift_m > hi))) * dt,
            "wall_s": time.perf_counter() - wall}
    plan = replace(outcome.plan, maneuvers=scaled(ms, scales, " (again, with the out-of-plane node burns)"))
    out = replace(outcome, plan=plan, truth_run=new_run, provenance={**prov, "node_burn_targeting": info})
    if info["truth_time_outside_band_s"] > 0.0 and req.strategy in OPTIMISED_STRATEGIES:
        out = _resolve_with_node_burns(req, out, sc, prop, oop, margin)
    return out


def _resolve_with_node_burns(req: PlanRequest, outcome: PlanOutcome, sc: Case, prop: Any, oop: list[Burn],
                             margin_m: float) -> PlanOutcome:
    """The optimal strategy solved again on the D'' and dḊ/dΔa identified from the truth run *with* the node burns
    (``analytics.targeting.identify``, as the strategy's own second round does on its in-plane-only run), twice the
    margin, and targeted in the truth with the node burns; kept when its truth D spends less time outside the band.

    Why (docs/ltdn.md §9): the plane change moves the LTDN's path by minutes (CBERS: 8 min 700 days after a 0.024°
    change), and with it the solar inclination drift (≈ 1 % per minute of LTDN) and the density the drag sees at
    that local time: measured in the truth, D'' moves by ≈ 0.08 m/day² (≈ 0.3 % of the drag's), tens of metres on
    a 50-day arc across the band, which the burns' sizes alone (their epochs fixed) cannot take up. The strategy's
    model was identified without the node burns."""
    from analytics.strategies import DDOT_STEP_S, optimal_prediction, solve_optimal
    from analytics.targeting import TARGET_TOL_M, execute, identify, scaled, target_in_truth
    from planner.plan import PlanStatus
    from planner.prediction import DdotProfile, DriftState, PredictionModel

    wall = time.perf_counter()
    run = outcome.truth_run
    info: dict[str, Any] = dict(outcome.provenance["node_burn_targeting"])
    ms = sorted(outcome.plan.maneuvers, key=lambda m: m.epoch_s)
    ep = np.array([m.epoch_s for m in ms])
    da = np.array([m.delta_a_m for m in ms])
    prof_id, _, v0_id, gam_id, rms = identify(run.t_s, run.drift_m, ep, da, sc.horizon_s + DDOT_STEP_S)
    x0 = outcome.provenance.get("initial_drift_state", {})
    x = DriftState(0.0, sc.drift0_m, v0_id, float(x0.get("ex", sc.mean0.ex)), float(x0.get("ey", sc.mean0.ey)))
    ddot = DdotProfile(np.asarray(prof_id.t_s, dtype=float), prof_id.ddot_mps2,
                       source=f"{prof_id.source}, identified with the out-of-plane node burns")
    m2 = 2.0 * margin_m
    resolved = solve_optimal(req, req.strategy, sc, ddot, gam_id, x, m2)
    rec: dict[str, Any] = {"identified_fit_rms_m": rms, "margin_m": m2, "status": resolved.status.value,
                           "maneuvers": len(resolved.maneuvers)}
    if not resolved.maneuvers or resolved.status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED):
        info["resolve"] = {**rec, "kept": False, "wall_s": time.perf_counter() - wall}
        return replace(outcome, provenance={**outcome.provenance, "node_burn_targeting": info})
    ms2 = sorted(resolved.maneuvers, key=lambda m: m.epoch_s)
    model = replace(PredictionModel.from_reference(sc.ref, ddot), gain_per_s=gam_id)
    ends = np.array([*(m.epoch_s for m in ms2[1:]), sc.horizon_s])
    d_next = model.predict(x, ms2, ends).d_m
    u0 = float(sc.mean0.u_rad)
    tg = target_in_truth(prop, sc.y0, sc.track, u0, ms2, d_next, sc.horizon_s, sc.band_m, gam_id, 0.5 * m2,
                         tol_m=max(TARGET_TOL_M, 0.25 * m2), e0_dev=sc.e0_dev, extra_burns=oop)
    scales = list(tg.scales) + [1.0] * (len(ms2) - len(tg.scales))
    run2 = execute(prop, sc.y0, sc.track, u0, ms2, sc.horizon_s, scales, e0_dev=sc.e0_dev, extra_burns=oop)
    lo, hi = sc.band_m
    out2 = float(np.sum((run2.drift_m < lo) | (run2.drift_m > hi))) * float(run2.t_s[1] - run2.t_s[0])
    kept = out2 < float(info["truth_time_outside_band_s"])
    rec |= {**tg.to_dict(), "truth_min_drift_m": float(run2.drift_m.min()),
            "truth_max_drift_m": float(run2.drift_m.max()), "truth_time_outside_band_s": out2, "kept": kept,
            "wall_s": time.perf_counter() - wall}
    info["resolve"] = rec
    prov = {**outcome.provenance, "node_burn_targeting": info}
    if not kept:
        return replace(outcome, provenance=prov)
    plan = replace(outcome.plan, maneuvers=scaled(ms2, scales, " (re-solved on the model identified with the "
                                                               "out-of-plane node burns)"))
    pred = optimal_prediction(sc.ref, ddot, x, resolved, sc.horizon_s, gam_id)
    return replace(outcome, plan=plan, truth_run=run2, prediction=pred, provenance=prov)


# --- the truth check ------------------------------------------------------------------------------------

LTDN_SERIES_KEY = "ltdn_series"  # verification.summary[LTDN_SERIES_KEY] = {"t_days", "offset_min", "inclination_deg"}


def out_of_plane_burns(part: LtdnPlan | None, a_m: float) -> list[Burn]:
    """The node burns of the plan's out-of-plane maneuvers as the truth's impulses (the module: normal component
    times sinc(nτ/2), τ the burn's duration at the reference's mean motion n)."""
    if part is None:
        return []
    n = math.sqrt(MU_EARTH / a_m**3)
    out = []
    for m in part.schedule.maneuvers:
        for b in m.burns:
            half = 0.5 * n * b.duration_s
            eff = math.sin(half) / half if half > 1e-12 else 1.0
            r, t, nn = b.dv_rtn_mps
            out.append(Burn(float(b.t_s), np.array([r, t, nn * eff])))
    return out


@dataclass(frozen=True)
class TruthLtdn:
    """The truth's mean LTDN offset from nominal (min) and inclination (deg) along a truth run."""

    t_s: np.ndarray
    offset_min: np.ndarray
    inclination_deg: np.ndarray
    half_band_min: float
    initial_offset_min: float  # at t = 0 from the case's mean elements (the series' first sample is an average
    initial_inclination_deg: float  # over the first orbit, which may hold a burn)

    @property
    def outside(self) -> np.ndarray:
        return np.asarray(np.abs(self.offset_min) > self.half_band_min + 1e-9)

    @property
    def days_outside(self) -> float:
        dt = float(self.t_s[1] - self.t_s[0]) if self.t_s.size > 1 else 0.0
        return float(np.count_nonzero(self.outside)) * dt / SECONDS_PER_DAY

    def summary(self, max_points: int = 1000) -> dict[str, Any]:
        off, inc = self.offset_min, self.inclination_deg
        keep = np.unique(np.round(np.linspace(0, off.size - 1, min(off.size, max_points))).astype(int))
        out: dict[str, Any] = {
            "ltdn_band_min": self.half_band_min, "ltdn_min_excursion_min": float(off.min()),
            "ltdn_max_excursion_min": float(off.max()), "ltdn_max_abs_excursion_min": float(np.max(np.abs(off))),
            "days_outside_ltdn_band": self.days_outside, "ltdn_within_band": not bool(self.outside.any()),
            "ltdn_initial_offset_min": self.initial_offset_min, "ltdn_final_offset_min": float(off[-1]),
            "inclination_initial_deg": self.initial_inclination_deg, "inclination_final_deg": float(inc[-1]),
            "inclination_min_deg": float(inc.min()), "inclination_max_deg": float(inc.max()),
            LTDN_SERIES_KEY: {"t_days": (self.t_s[keep] / SECONDS_PER_DAY).tolist(),
                              "offset_min": off[keep].tolist(), "inclination_deg": inc[keep].tolist()},
        }
        if self.outside.any():
            k = int(np.argmax(self.outside))
            out["ltdn_first_exit_day"] = float(self.t_s[k]) / SECONDS_PER_DAY
        return out


def truth_ltdn(t_s: np.ndarray, raan_avg_rad: np.ndarray, i_avg_rad: np.ndarray, sc: Case,
               half_band_min: float, raan0_avg_rad: float | None = None, i0_avg_rad: float | None = None) -> TruthLtdn:
    """Mean LTDN and inclination of a truth run from its orbit-averaged node and inclination, started at the
    case's mean elements (the averaged osculating Ω and i carry a constant bias against the Brouwer mean ones:
    it is removed the way ``analytics.targeting`` removes e's, by following the averaged value from the mean one;
    ``raan0_avg_rad``, ``i0_avg_rad``: the averages at t = 0 of the burn-free orbit, default the series' first),
    the local time against the mean Sun (models.ltdn)."""
    t = np.asarray(t_s, dtype=float)
    r0 = float(raan_avg_rad[0]) if raan0_avg_rad is None else raan0_avg_rad
    i0 = float(i_avg_rad[0]) if i0_avg_rad is None else i0_avg_rad
    raan = np.asarray(raan_avg_rad, dtype=float) - r0 + float(sc.mean0.raan_rad)
    inc = np.asarray(i_avg_rad, dtype=float) - i0 + float(sc.mean0.i_rad)
    lt = np.asarray(ltdn_h(raan, jd_tt(sc.epoch) + t / SECONDS_PER_DAY))
    off = np.asarray(local_time_offset_min(lt, sc.ref.ltdn_h), dtype=float)
    off0 = float(local_time_offset_min(ltdn_h(float(sc.mean0.raan_rad), jd_tt(sc.epoch)), sc.ref.ltdn_h))
    return TruthLtdn(t, off, np.degrees(inc), float(half_band_min), off0, math.degrees(float(sc.mean0.i_rad)))


TRUTH_METHOD = ("truth: open-loop Cowell run (analytics.verify) of the in-plane and out-of-plane burns together, "
                "the mean LTDN from the orbit-averaged node against the mean Sun (models.ltdn)")


def with_truth_check(part: LtdnPlan, verification: VerificationOut) -> LtdnPlan:
    """The plan's LTDN block with the truth check's figures (when the verification ran it): ``check`` says
    ``truth``, the model's curve is kept and named as the model's."""
    s = verification.summary
    if "ltdn_within_band" not in s:
        return part
    r = part.report
    report = r.model_copy(update={
        "check": "truth", "method": f"{TRUTH_METHOD}; the curve t_days/offset_min is the model's ({r.method})",
        "truth_min_excursion_min": s["ltdn_min_excursion_min"], "truth_max_excursion_min": s["ltdn_max_excursion_min"],
        "truth_days_outside_band": s["days_outside_ltdn_band"], "truth_inside_band": s["ltdn_within_band"]})
    return replace(part, report=report)


# --- the closed loop with the node burns ----------------------------------------------------------------

@dataclass(frozen=True)
class ClosedLoopLtdn:
    """A closed-loop run (``analytics.closed_loop.simulate``) that executes the LTDN schedule's node burns."""

    result: Any  # analytics.closed_loop.SimulationResult
    part: LtdnPlan
    ltdn: TruthLtdn
    summary: dict[str, Any]


def closed_loop_with_ltdn(req: PlanRequest, law: str = "nlp-mpc", navigation: bool = True, seed: int = 1,
                          progress: Any = None, execute_node_burns: bool = True) -> ClosedLoopLtdn:
    """The request's case in Galski & Orlando's closed loop (``law``: an in-plane controller of
    ``analytics.scenario``) with the out-of-plane maneuvers of :func:`ltdn_part` executed in it: each group of node
    burns at the passes of its nodes the navigator's estimate predicts (``closed_loop.NodeBurnCommand``), their
    impulse equivalents in the truth (:func:`out_of_plane_burns`); the in-plane controller sees the plane change
    only through the drift it leaves (its tangential parts cancel ∂Ḋ/∂i Δi). Judged on the truth: D against the
    ground-track band, the mean LTDN (:func:`truth_ltdn`, daily orbit-averaged node and inclination) against
    ±``ltdn_band_min``; in-plane and out-of-plane ΔV, propellant and counts apart. ``execute_node_burns=False``:
    the same run without them (the reference the band is held against)."""
    from analytics.case import build_case
    from analytics.closed_loop import NodeBurnCommand, SimulationConfig, simulate
    from analytics.scenario import Scenario, build_controller, ddot_model
    from planner.plan import Plan, PlanStatus

    band = req.ltdn_band_min
    if band is None:
        raise ValueError("closed_loop_with_ltdn: the request has no ltdn_band_min")
    wall = time.perf_counter()
    sc = build_case(req, with_profile=True)
    if sc.profile is None:  # pragma: no cover - build_case(with_profile=True)
        raise ValueError("closed_loop_with_ltdn: no solar profile")
    empty = Plan(strategy=req.strategy, status=PlanStatus.OPTIMAL, horizon_s=sc.horizon_s)
    part = ltdn_part(req, PlanOutcome(plan=empty, scenario=sc), sc)  # node times on the model's phase
    eqs = out_of_plane_burns(part, sc.ref.a_m)
    nodes = [(j, b) for j, m in enumerate(part.schedule.maneuvers) for b in m.burns]
    cmds = [NodeBurnCommand(eq.t_s, 0.0 if b.node == "ascending" else math.pi,
                            (float(eq.dv_rtn_mps[0]), float(eq.dv_rtn_mps[1]), float(eq.dv_rtn_mps[2])), j)
            for eq, (j, b) in zip(eqs, nodes, strict=True)] if execute_node_burns else []
    lo, hi = sc.band_m
    lsc = Scenario(law=law, profile=sc.profile, deadband_m=0.5 * (hi - lo), days=req.horizon_days,
                   navigation=navigation, epoch=sc.epoch, seed=seed, satellite=sc.satellite, reference=sc.ref)
    ddot = ddot_model(lsc.ddot, sc.profile, sc.satellite, sc.ref, sc.epoch, lsc.days)
    controller = build_controller(lsc, sc.ref, ddot, limits_m=(lo, hi))
    cfg = SimulationConfig(days=req.horizon_days, deadband_m=max(abs(lo), abs(hi)), navigation=navigation, seed=seed)
    res = simulate(cfg, controller, sc.profile, sc.satellite, sc.ref, sc.epoch, progress, forecast_profile=sc.profile,
                   initial=(sc.y0, sc.track), node_burns=cmds)
    oop = res.out_of_plane
    assert oop is not None  # node_burns was given
    # the averages at t = 0 of the burn-free orbit (the loop's first window may hold a node burn), as the verifier
    from models.elements import nonsingular_arrays
    from models.propagator import orbit_average
    from models.truth import default_truth

    period = 2.0 * math.pi / sc.ref.u_dot
    t0 = np.arange(0.0, max(ANCHOR_S, 2.0 * period), cfg.dt_c_s)
    el0 = nonsingular_arrays(default_truth(sc.satellite, sc.epoch, sc.profile, sc.ref).propagate(sc.y0, t0)[0])
    lt = truth_ltdn(np.asarray(oop["t_s"]), np.asarray(oop["raan_avg_rad"]), np.asarray(oop["i_avg_rad"]), sc, band,
                    float(orbit_average(t0, el0["raan"], period)[0]), float(orbit_average(t0, el0["i"], period)[0]))
    d = np.asarray(res.samples.true_drift_m, dtype=float)
    out_d = float(np.count_nonzero((d < lo) | (d > hi))) * cfg.dt_c_s / SECONDS_PER_DAY
    s = res.summary
    node_err = [math.degrees(abs((b["truth_u_rad"] + 0.5 * math.pi) % math.pi - 0.5 * math.pi)) for b in oop["burns"]]
    summary: dict[str, Any] = {
        "law": law, "navigation": navigation, "seed": seed, "days": req.horizon_days,
        "ground_track_band_m": [lo, hi], "ltdn_band_min": band,
        "in_plane_count": int(s["maneuver_count"]), "in_plane_dv_mps": float(s["total_dv_mps"]),
        "in_plane_propellant_kg": float(s["propellant_kg"]),
        "out_of_plane_maneuvers": len(part.schedule.maneuvers), "out_of_plane_burns": len(oop["burns"]),
        "out_of_plane_dv_mps": float(sum(b["dv_mps"] for b in oop["burns"])),
        "out_of_plane_propellant_kg": float(sum(b["propellant_kg"] for b in oop["burns"])),
        "node_burns_unexecuted": int(oop["unexecuted"]),
        "node_burn_u_error_deg_max": max(node_err) if node_err else 0.0,
        "drift_min_m": float(d.min()), "drift_max_m": float(d.max()), "days_outside_ground_track_band": out_d,
        "ltdn_min_excursion_min": float(lt.offset_min.min()), "ltdn_max_excursion_min": float(lt.offset_min.max()),
        "days_outside_ltdn_band": lt.days_outside,
        "both_bands_held": out_d == 0.0 and lt.days_outside == 0.0,
        "rejected_commands": int(s["rejected_commands"]), "unexecuted_commands": int(s["unexecuted_commands"]),
        "final_mass_kg": float(s["final_mass_kg"]), "wall_s": time.perf_counter() - wall,
    }
    summary["total_dv_mps"] = float(s["total_dv_mps"]) + summary["out_of_plane_dv_mps"]
    summary["total_propellant_kg"] = float(s["propellant_kg"]) + summary["out_of_plane_propellant_kg"]
    return ClosedLoopLtdn(res, part, lt, summary)
