"""The plan-level strategies, peers in one registry (``analytics.registry.default_registry``).

``kuga`` -- Kuga's laws cycle by cycle on the mean-element prediction (orbit mechanics in planner/kuga_schedule.py)
-----------------------------------------------------------------------------------------------------------------
See :func:`kuga_strategy`.


``nlp``, ``milp`` -- the optimal planners (planner/nlp.py, planner/milp.py)
---------------------------------------------------------------------------
From the caller's state: D at epoch (the request's, or from the reference grid, ``analytics.case``), Ḋ and
dḊ/dΔa from the mean-element model at the state's mean elements (``planner.prediction``), the e vector of
the state; the D-ddot forecast is the mean-element model's along that state on the request's solar profile
(drag at the reference altitude plus the luni-solar terms), sampled every 6 h. The request's constraints
become :class:`planner.nlp.PlanOptions` (:func:`plan_options`). After the solve, every burn is targeted in
the truth (``analytics.targeting``): the plan keeps a margin of 1 % of the half band (≥ 7 m) inside the band
for the prediction model's in-arc error; round 0 corrects the sizes arc by arc (an arc ending within a quarter
of the margin of its aim is not re-run); if the truth still leaves the band, round 1 re-plans on the D'' and
dḊ/dΔa identified from round 0's truth run, with Ḋ0 refit on that run's burn-free coast (:func:`_coast_rate`),
and targets again (before, round 0 had no margin, and every arc
that touched an edge in the model ended a few metres outside it in the truth, so every plan took two
rounds). Each round's corrections, clearances and identified bias are in
``provenance.truth_targeting``. The plan's drift prediction is the planner's own model on its own solution
(:func:`optimal_prediction`); the verification draws the truth D(t) of the returned, targeted burns. The
proven minimum-fuel bound of the same forecast is in ``provenance.fuel_bound`` (``planner.fuel_bound``).

``galski``, ``constant`` -- the closed-loop laws (planner/galski.py)
--------------------------------------------------------------------
Galski & Orlando's variable-amplitude law (``GalskiController``) and the constant-amplitude law of
their earlier study (``ConstantAmplitudeController``) are feedback laws, not planners: their
"plan" is what they command when they run. :func:`closed_loop_law_strategy` runs them exactly as
``trackkeeper simulate`` does (``analytics.scenario.build_controller`` / ``ddot_model``: D-ddot from
the mean-element model on the request's profile, the paper's smoothing windows moved to whole orbits,
3 m steps for the constant law) inside ``analytics.closed_loop.simulate`` over the request's horizon,
and returns the maneuvers the simulator *executed* as a :class:`~planner.plan.Plan`. The galski law
runs with ``ddot_mode="arc"`` (Eq 12 generalised to the forecast's D-ddot over the coming arc), the
variant the main job compares with and benchmarks/results/galski_year.md calls "tk": the paper's
instant D-ddot lets the moderate year overshoot D_min to about -6.4 km at ±3.9 km (measured,
noise-free) against about -4.3 km. ``trackkeeper simulate --law galski --ddot-mode arc --noise-free``
is the same loop.

Choice of model (deliberate): the closed loop runs on the **truth** (Cowell J2..J6, NRLMSIS 2.1 drag on
the request's profile, Sun and Moon) -- the only plant analytics drives these controllers with
(the mean-element model has no closed-loop driver) -- but **noise-free** (``navigation=False``: the
controller sees the truth state, no GPS fixes, no navigator, no execution errors). The plan is then
deterministic (the request has no seed) and is "what the law commands if the predicted profile comes
true"; the GPS/navigator closed loop is ``trackkeeper simulate`` (its ``--noise-free`` flag gives this
plan's loop). The controller's forecast is the request's profile, which also drives the truth.

Cost (measured on this machine, one core, CBERS, moderate, ±3.9 km): the noise-free closed loop takes
~25-35 s per simulated year (the GPS + navigator loop ~50 s), and the registered open-loop truth
verification of the executed burns another ~25-37 s (it propagates the truth twice). **A year-long
galski plan request takes about 67 s** (``POST /v1/plans``, 365 days, ±3.9 km; 81 s when it is the
first in a fresh worker process), beyond the ~30 s asked of a plan request; the service's
``plan_timeout_s`` (600 s) allows several years.

Limits: ``simulate`` starts on the reference orbit, so only ``initial_state.kind = on_reference`` is
accepted (its ``drift_m`` and ``argument_of_latitude_deg`` are honoured exactly: the simulator's track
starts at D = 0 on the same state, so its D is the request's minus ``drift_m`` and the band is shifted
by the same amount); element or Cartesian initial states are rejected (422, ``initial_state.kind``).
The constant-amplitude law only uses D_max (its burns always raise a).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, replace
from typing import Any

import numpy as np

from analytics.case import Case, build_case
from analytics.outcome import DriftPrediction, PlanOutcome
from analytics.plan_result import MAX_SERIES_POINTS, iso_epoch
from analytics.schema import MIN_CLOSED_LOOP_DAYS, PlanRequest, PresetProfile
from models.constants import MU_EARTH, SECONDS_PER_DAY
from models.errors import InputError
from models.reference import frozen_eccentricity
from models.satellite import propellant_for_dv
from models.truth import default_truth, mean_element_model
from planner.kuga_schedule import (
    CHUNK_S,
    SAMPLE_MIN_S,
    boundary_crossing,
    cycle_decay,
    drift_along,
    drift_rate,
    eccentricity_correction,
)
from planner.nlp import PlanOptions, plan_optimal
from planner.plan import Infeasibility, Maneuver, Plan, PlanStatus
from planner.prediction import (
    DdotProfile,
    DriftState,
    Margins,
    PredictionModel,
    ddot_profile_from_mean_model,
    drift_gain_from_mean_model,
    drift_rate_from_mean_model,
)

DDOT_STEP_S = 6 * 3600.0
PREDICTION_STEP_S = 3600.0  # s, finest grid of the optimal plans' drift prediction
PREDICTION_MAX_POINTS = 4000  # the grid is coarsened beyond this (the presentation keeps 2000)
CLOSED_LOOP_LAWS = ("galski", "constant")
GALSKI_DDOT_MODE = "arc"
TARGET_MARGIN_FRACTION = 0.01  # a targeted plan's margin inside the band: 1 % of the half band ...
TARGET_MARGIN_MIN_M = 7.0  # ... and at least this (benchmarks/results/planner_truth.md)
TARGET_TOL_FRACTION = 0.25  # an arc's truth end within this fraction of the margin of its aim is not re-run
MAX_MANEUVERS = 5000  # a plan with more is cut ("limit" status)
BURN_LEAD_S = 60.0  # s, a closed-loop burn's maneuver epoch precedes its execution by this much


# ==================================================================================================
# nlp / milp
# ==================================================================================================
def optimal_model_name(source: str) -> str:
    return (f"planner prediction model (D-ddot samples from the {source}, Galski Eq 13 gain, J2 e-vector "
            "rotation): the optimal planner's own model, not an independent check")


def optimal_prediction(ref: Any, ddot: DdotProfile, x0: DriftState, plan: Plan, horizon_s: float,
                       gain_per_s: float | None = None) -> DriftPrediction:
    """D(t) of ``planner.prediction.PredictionModel`` with the plan's maneuvers on a grid over the horizon.

    The grid is ``PREDICTION_STEP_S`` (coarser for long horizons) plus the maneuver epochs themselves
    and the horizon's end, so the vertices of the piecewise-parabolic track are all sampled. The
    mean-a column is the offset equivalent to the predicted drift rate, Ḋ / γ (γ = dḊ/dΔa).
    """
    model = PredictionModel.from_reference(ref, ddot)
    if gain_per_s is not None:
        model = replace(model, gain_per_s=gain_per_s)
    step = max(PREDICTION_STEP_S, horizon_s / PREDICTION_MAX_POINTS)
    epochs = [m.epoch_s for m in plan.maneuvers if 0.0 <= m.epoch_s <= horizon_s]
    grid = np.unique(np.concatenate([np.arange(0.0, horizon_s, step), np.asarray(epochs, dtype=float), [horizon_s]]))
    track = model.predict(x0, plan.maneuvers, grid)
    return DriftPrediction(optimal_model_name(ddot.source), np.asarray(track.t_s, dtype=float),
                           np.asarray(track.d_m, dtype=float), np.asarray(track.d_dot_mps) / model.gain_per_s)


def plan_options(req: PlanRequest, strategy: str, margin_m: float = 0.0,
                 first_clearance_m: float | None = None) -> PlanOptions:
    """The request's constraints as planner options (times in s since the epoch); ``margin_m`` adds a
    navigation-like margin (the targeting round's allowance for the in-arc model error). ``first_clearance_m``:
    the initial state's distance to the band; the first arc's margin is cut to it where it is less (a state
    inside the band but within the margin, e.g. a chained budget period that starts where the last one's
    arc met the margin, is a legal start that needs its first burn at once, not an infeasible one)."""
    c = req.constraints
    ep = req.epoch

    def secs(iv: Any) -> tuple[float, float]:
        return ((iv.start - ep).total_seconds(), (iv.end - ep).total_seconds())

    sigma = math.hypot(c.navigation_sigma_m, margin_m / 3.0)
    sigma0 = None
    if first_clearance_m is not None and c.n_sigma > 0.0 and c.n_sigma * sigma > first_clearance_m:
        sigma0 = max(first_clearance_m, 0.0) / c.n_sigma
    margins = Margins(xi=c.decay_uncertainty, epsilon_m=c.execution_error_m, sigma_d_m=sigma, n_sigma=c.n_sigma,
                      sigma_d0_m=sigma0)
    return PlanOptions(strategy="milp" if strategy == "milp" else "nlp", propellant_budget_kg=req.fuel_budget_kg,
                       e_tolerance=req.eccentricity_tolerance, min_spacing_s=c.min_spacing_hours * 3600.0,
                       windows=None if c.windows is None else [secs(w) for w in c.windows],
                       blackouts=[secs(b) for b in c.blackouts], max_dv_per_burn_mps=c.max_dv_per_burn_mps,
                       margins=margins)


def _fuel_bound(req: PlanRequest, sc: Case, prof: DdotProfile, gain: float, x0: DriftState) -> dict[str, Any]:
    """The proven minimum-fuel bound of the planned problem (planner.fuel_bound, cvxpy + Clarabel) on the same
    forecast, gain and initial state; window/spacing constraints are not in it, so it stays a lower bound."""
    from planner.fuel_bound import propellant_bounds

    try:
        fb = propellant_bounds(sc.ref, prof.t_s, prof.ddot_mps2, x0.d_m, x0.d_dot_mps, sc.band_m, sc.horizon_s,
                               satellite=sc.satellite, e0=(x0.ex, x0.ey), e_tolerance=req.eccentricity_tolerance,
                               gain_per_s=gain)
    except (InputError, ArithmeticError, RuntimeError) as exc:
        return {"status": "error", "message": f"{type(exc).__name__}: {exc}"}
    return {"status": fb.status.value, "lower_kg": fb.lower_kg, "upper_kg": fb.upper_kg,
            "grid_step_s": fb.grid_step_s, "solve_s": fb.solve_s, "solver": fb.solver, "message": fb.message}


COAST_MIN_S = 86400.0  # s: a burn-free coast shorter than this leaves the identified year-long Ḋ0 as it is


def _coast_rate(run: Any, model: PredictionModel, x0: DriftState, t_first_s: float, period_s: float,
                v_fit_mps: float) -> float:
    """Ḋ0 for a second planning round: the one that puts the identified model on the truth's burn-free coast.

    The year-long identification fits Ḋ0 together with daily D'' nodes, and the two trade against each other over
    the first days (an e = 1.5e-3 state: Ḋ0 identified at 13 m/day where the coast's is 49). The coast before the
    first burn is where the first burn's epoch is decided, so Ḋ0 is refit there with D0 and the identified D''
    held: least squares of D_truth(t) − D0 − ∬D'' = Ḋ0 t over the coast (its last half orbit left out: the first
    burn's averaging window). A coast shorter than ``COAST_MIN_S`` (a first burn at once) keeps ``v_fit_mps``."""
    t = np.asarray(run.t_s, dtype=float)
    on = t <= t_first_s - 0.5 * period_s
    if t_first_s - 0.5 * period_s < COAST_MIN_S or int(np.sum(on)) < 3:
        return v_fit_mps
    tc = t[on]
    base = model.predict(DriftState(0.0, x0.d_m, 0.0, x0.ex, x0.ey), [], tc).d_m
    r = np.asarray(run.drift_m, dtype=float)[on] - base
    return float(r @ tc / (tc @ tc))


def solve_optimal(req: PlanRequest, strategy: str, sc: Case, ddot: DdotProfile, gain_per_s: float, x: DriftState,
                  margin_m: float) -> Plan:
    """One nlp / milp solve of the case on a D'' profile and gain, from drift state ``x``, ``margin_m`` inside the
    band, its free-phase pairs centred (the solve of :func:`_optimal`'s rounds, and of
    ``analytics.ltdn_plan``'s re-solve on the model identified with the node burns)."""
    from analytics.targeting import centre_free_pairs

    lo, hi = sc.band_m
    p = plan_optimal(sc.ref, ddot.t_s, ddot.ddot_mps2, x.d_m, x.d_dot_mps, sc.band_m, sc.horizon_s,
                     satellite=sc.satellite, options=plan_options(req, strategy, margin_m, min(hi - x.d_m, x.d_m - lo)),
                     ex0=x.ex, ey0=x.ey, gain_per_s=gain_per_s)
    return replace(p, maneuvers=centre_free_pairs(p.maneuvers, float(sc.mean0.u_rad), sc.ref.u_dot))


def _optimal(req: PlanRequest, strategy: str) -> PlanOutcome:
    """nlp / milp from the caller's state, targeted in the truth (see the module docstring)."""
    from analytics.targeting import TARGET_TOL_M, burn_times, execute, identify, scaled, target_in_truth
    from models.truth import InitialState

    sc = build_case(req, with_profile=True)
    if sc.profile is None:
        raise InputError("solar_profile: the optimal planners need a solar profile for the D-ddot forecast")
    prop = default_truth(sc.satellite, sc.epoch, sc.profile, sc.ref)
    mp, _ = mean_element_model(prop, sc.ref)
    ini = InitialState(sc.y0, sc.mean0, sc.track)  # the caller's state, not the reference's
    grid = np.arange(0.0, sc.horizon_s + 2 * DDOT_STEP_S, DDOT_STEP_S)
    prof = ddot_profile_from_mean_model(mp, ini, grid)
    gain = drift_gain_from_mean_model(mp, sc.ref, sc.x0)
    d_dot0 = drift_rate_from_mean_model(mp, ini)
    x0 = DriftState(0.0, sc.drift0_m, d_dot0, float(sc.mean0.ex), float(sc.mean0.ey))
    lo, hi = sc.band_m

    def solve(ddot: DdotProfile, gain_per_s: float, x: DriftState, margin_m: float) -> Plan:
        return solve_optimal(req, strategy, sc, ddot, gain_per_s, x, margin_m)

    # a plan to be targeted in the truth keeps a margin inside the band from its first solve: the prediction
    # model's in-arc error (a few 0.1 % of D'') would otherwise put every arc that touches the edge outside it
    margin = max(TARGET_MARGIN_MIN_M, TARGET_MARGIN_FRACTION * 0.5 * (hi - lo)) if req.truth_targeting else 0.0
    t_solve = time.perf_counter()
    plan = solve(prof, gain, x0, margin)
    solve_s = time.perf_counter() - t_solve
    solved = plan
    model = replace(PredictionModel.from_reference(sc.ref, prof), gain_per_s=gain)
    x_plan = x0
    targeting: dict[str, Any] = {"enabled": bool(req.truth_targeting and plan.maneuvers)}
    final_run = None  # the truth run of the returned maneuvers (the verifier reuses it)
    finite = all(math.isfinite(m.epoch_s) and math.isfinite(m.delta_a_m) for m in plan.maneuvers)
    u0 = float(sc.mean0.u_rad)
    if targeting["enabled"] and finite and plan.status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED):
        rounds: list[dict[str, Any]] = []
        kept: tuple[float, Plan, Plan, Any, PredictionModel, DriftState, int] | None = None  # the round returned
        for rnd in range(2):
            ms = sorted(plan.maneuvers, key=lambda m: m.epoch_s)
            ends = np.array([*(m.epoch_s for m in ms[1:]), sc.horizon_s])
            d_next = model.predict(x_plan, ms, ends).d_m
            tg = target_in_truth(prop, sc.y0, sc.track, u0, ms, d_next, sc.horizon_s, sc.band_m, model.gain_per_s,
                                 0.5 * margin, tol_m=max(TARGET_TOL_M, TARGET_TOL_FRACTION * margin),
                                 e0_dev=sc.e0_dev)
            scales = list(tg.scales) + [1.0] * (len(ms) - len(tg.scales))
            run = tg.run or execute(prop, sc.y0, sc.track, u0, ms, sc.horizon_s, scales, e0_dev=sc.e0_dev)
            out = float(np.sum((run.drift_m < lo) | (run.drift_m > hi))) * float(run.t_s[1] - run.t_s[0])
            ep = np.array([m.epoch_s for m in ms])
            da = np.array([m.delta_a_m * s for m, s in zip(ms, scales, strict=True)])
            try:
                prof_id, _, v0_id, gam_id, rms = identify(run.t_s, run.drift_m, ep, da, sc.horizon_s + DDOT_STEP_S)
                bias: dict[str, Any] = {
                    "ddot_scale": float(np.mean(prof_id.ddot(grid[grid <= sc.horizon_s])) /
                                        np.mean(prof.ddot(grid[grid <= sc.horizon_s]))),
                    "gain_ratio": gam_id / model.gain_per_s, "fit_rms_m": rms}
            except InputError as exc:  # a fit whose D'' leaves DdotProfile's range (a 5-year LTDN plan did): no
                prof_id, bias = None, {"error": str(exc)}  # second round on it; the round is still returned
            rounds.append({"round": rnd, "margin_m": margin, "maneuvers": len(ms), **tg.to_dict(),
                           "truth_min_drift_m": float(run.drift_m.min()),
                           "truth_max_drift_m": float(run.drift_m.max()),
                           "truth_time_outside_band_s": out, "identified_bias": bias})
            if kept is None or out <= kept[0]:  # a second round that does worse in the truth is not returned
                # (plan: the model's own solution before the truth corrections, kept for the prediction)
                kept = (out, replace(plan, maneuvers=scaled(ms, scales)), plan, run, model, x_plan, rnd)
            if out == 0.0 or rnd == 1 or prof_id is None:
                break
            # second round: the model identified from this truth run, and twice the margin (the in-arc error of
            # the first round's model went past it)
            model = replace(model, ddot=prof_id, gain_per_s=gam_id)
            v0 = _coast_rate(run, model, x0, burn_times(ms[0], u0, sc.ref.u_dot)[0], 2.0 * math.pi / sc.ref.u_dot,
                             v0_id)
            x_plan = DriftState(0.0, x0.d_m, v0, x0.ex, x0.ey)  # D0 is known
            margin *= 2.0
            grid_id = np.asarray(prof_id.t_s, dtype=float)
            replanned = solve(DdotProfile(grid_id, prof_id.ddot_mps2, source=prof_id.source), gam_id, x_plan, margin)
            if not replanned.maneuvers or replanned.status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED):
                break
            plan = replanned
        assert kept is not None
        _, plan, solved, final_run, model, x_plan, targeting["returned_round"] = kept
        targeting["rounds"] = rounds
    targeting["wall_s"] = time.perf_counter() - t_solve - solve_s
    targeting["first_solve_s"] = solve_s
    # the prediction is the planner's model on its own solution (the sizes it solved for); the maneuvers are the
    # truth-targeted ones (each reason names its correction) and the verification draws their truth D(t)
    prediction = (optimal_prediction(sc.ref, model.ddot, x_plan, solved, sc.horizon_s, model.gain_per_s)
                  if finite else None)
    provenance: dict[str, Any] = {"fuel_bound": _fuel_bound(req, sc, prof, gain, x0)}
    provenance |= {"initial_drift_state": {"d_m": x0.d_m, "d_dot_m_per_day": x0.d_dot_mps * SECONDS_PER_DAY,
                                         "ex": x0.ex, "ey": x0.ey, "gain_per_s": gain,
                                         "source": "the caller's state through the mean-element model"},
                  "truth_targeting": targeting}
    return PlanOutcome(plan=plan, scenario=sc, prediction=prediction, provenance=provenance, truth_run=final_run)


def nlp_strategy(req: PlanRequest) -> PlanOutcome:
    return _optimal(req, "nlp")


def milp_strategy(req: PlanRequest) -> PlanOutcome:
    return _optimal(req, "milp")


# ==================================================================================================
# galski / constant
# ==================================================================================================
def closed_loop_model_name(law: str) -> str:
    return (f"closed-loop truth simulation (analytics.closed_loop: Cowell J2..J6, NRLMSIS 2.1 drag, Sun+Moon; "
            f"{law} law, noise-free navigation): one-orbit mean of the truth D")


def _law_parameters(controller: Any) -> dict[str, Any]:
    settings = getattr(controller, "settings", None)
    out: dict[str, Any] = asdict(settings) if settings is not None else {}
    out["controller"] = str(getattr(controller, "name", type(controller).__name__))
    out["min_spacing_s"] = getattr(controller, "min_spacing_s", None)
    out["warmup_s"] = getattr(controller, "warmup_s", None)
    return out


def _executed_to_maneuvers(sc: Case, executed: Any) -> tuple[Maneuver, ...]:
    """The simulator's executed commands in the Plan vocabulary.

    A tangential command is one burn started when commanded; its maneuver epoch is ``BURN_LEAD_S``
    before the burn and ``u1`` the mean argument of latitude at the burn (``u0 + u̇ t``), so the
    presentation (burn at the next pass of u1) and the open-loop verifier time it where it was executed.
    """
    from planner.two_burn import two_burn

    u0, u_rate = float(sc.mean0.u_rad), float(sc.ref.u_dot)
    two_pi = 2.0 * math.pi
    out: list[Maneuver] = []
    for m in executed:
        note = (f"; commanded {sc.epoch.isoformat()} + {m.t_command_s / SECONDS_PER_DAY:.4f} d, "
                f"realised Δa {m.realised_delta_a_m:.2f} m in the truth")
        if m.kind == "tangential":
            t_b = float(m.t_exec_s)
            u1 = (u0 + u_rate * t_b) % two_pi
            dv = math.copysign(float(m.dv_exec_mps), float(m.delta_a_cmd_m))
            out.append(Maneuver(epoch_s=max(0.0, t_b - BURN_LEAD_S), delta_a_m=float(m.delta_a_cmd_m), dv1_mps=dv,
                                u1_rad=u1, u2_rad=(u1 + math.pi) % two_pi, propellant_kg=float(m.propellant_kg),
                                reason=f"{m.reason}{note}"))
        else:  # a two-burn pair (not commanded by these laws; kept general)
            a = float(sc.ref.a_m)
            tb = two_burn(m.delta_a_cmd_m, m.delta_ex_cmd, m.delta_ey_cmd, a, math.sqrt(MU_EARTH / a))
            out.append(Maneuver(epoch_s=float(m.t_command_s), delta_a_m=float(m.delta_a_cmd_m),
                                delta_ex=float(m.delta_ex_cmd), delta_ey=float(m.delta_ey_cmd), dv1_mps=tb.dv1_mps,
                                dv2_mps=tb.dv2_mps, u1_rad=tb.u1_rad % two_pi, u2_rad=tb.u2_rad % two_pi,
                                propellant_kg=float(m.propellant_kg), reason=f"{m.reason}{note}"))
    return tuple(out)


def closed_loop_law_strategy(req: PlanRequest, law: str) -> PlanOutcome:
    """Run ``law`` (galski | constant) in the noise-free closed loop on the truth; see the module docstring."""
    from analytics.closed_loop import SimulationConfig, simulate
    from analytics.scenario import Scenario as LoopScenario
    from analytics.scenario import build_controller, ddot_model

    if law not in CLOSED_LOOP_LAWS:
        raise InputError(f"strategy: '{law}' is not one of {', '.join(CLOSED_LOOP_LAWS)}")
    if req.horizon_days < MIN_CLOSED_LOOP_DAYS:
        raise InputError(f"horizon_days: {req.horizon_days:g} days is outside the allowed range "
                         f"[{MIN_CLOSED_LOOP_DAYS:g}, ...] days for the closed-loop laws")
    sc = build_case(req, with_profile=True)
    if sc.profile is None:  # pragma: no cover - build_case(with_profile=True)
        raise InputError("solar_profile: the closed-loop laws need a solar profile")
    ref = sc.ref
    lo, hi = sc.band_m
    profile_name = req.solar_profile.name if isinstance(req.solar_profile, PresetProfile) else "request"
    lsc = LoopScenario(law=law, profile=profile_name, deadband_m=0.5 * (hi - lo), days=req.horizon_days,
                       navigation=False, epoch=sc.epoch, ddot_mode=GALSKI_DDOT_MODE)
    ddot = ddot_model(lsc.ddot, sc.profile, sc.satellite, ref, sc.epoch, lsc.days)
    controller = build_controller(lsc, ref, ddot, limits_m=(lo, hi))
    cfg = SimulationConfig(days=req.horizon_days, deadband_m=max(abs(lo), abs(hi)), navigation=False, seed=0)
    # from the caller's state, D on the case's reference track (D(0) = the request's or the state's D)
    res = simulate(cfg, controller, sc.profile, sc.satellite, ref, sc.epoch, forecast_profile=sc.profile,
                   initial=(sc.y0, sc.track))

    maneuvers = _executed_to_maneuvers(sc, res.maneuvers)
    t = np.asarray(res.samples.t_s, dtype=float)
    d = np.asarray(res.samples.true_drift_m, dtype=float)
    outside = (d < lo) | (d > hi)
    days_out = float(np.count_nonzero(outside)) * cfg.dt_c_s / SECONDS_PER_DAY
    s = res.summary
    loose = int(s["rejected_commands"]) + int(s["unexecuted_commands"])
    message = (f"{law} law in a noise-free closed loop on the truth: {len(maneuvers)} maneuvers executed over "
               f"{req.horizon_days:g} days; a feedback law, not optimised over the horizon; truth D in "
               f"[{d.min():.0f}, {d.max():.0f}] m")
    message += (f", {days_out:.2f} days outside the band" if days_out > 0.0 else ", inside the band")
    if loose:
        message += f"; {s['rejected_commands']} commands rejected, {s['unexecuted_commands']} left unexecuted"
    model_name = closed_loop_model_name(law)
    params = _law_parameters(controller)
    params.update({"ddot_source": lsc.ddot, "ddot_mode": lsc.ddot_mode,
                   "smoothing_windows_s": list(lsc.windows_s(2 * math.pi / ref.u_dot)),
                   "match_ripple": lsc.match_ripple, "limits_in_request_frame_m": [lo, hi]})
    provenance = {
        "solver": {"name": f"analytics.closed_loop.simulate + planner.galski.{type(controller).__name__}",
                   "status": PlanStatus.DEGRADED.value, "iterations": int(t.size)},
        "law": {"name": law, "parameters": params},
        "model": {"plant": "truth (Cowell)", "force_model": str(res.provenance["force_model"]),
                  "density": res.provenance["density"], "navigation": "noise-free (controller sees the truth)",
                  "dt_c_s": cfg.dt_c_s, "forecast": "the request's solar profile (also the truth's)",
                  "initial_state": "on the reference, the request's drift_m and argument of latitude"},
        "force_model": str(res.provenance["force_model"]),
        "atmosphere": res.provenance["density"],
    }
    diagnostics = {
        "closed_loop": {k: v for k, v in s.items() if k != "provenance"},
        "days_outside_band": days_out,
        "executed": [{"t_command_s": m.t_command_s, "t_exec_s": m.t_exec_s, "delta_a_cmd_m": m.delta_a_cmd_m,
                      "realised_delta_a_m": m.realised_delta_a_m, "dv_exec_mps": m.dv_exec_mps}
                     for m in res.maneuvers],
    }
    plan = Plan(strategy=law, status=PlanStatus.DEGRADED, horizon_s=sc.horizon_s, maneuvers=maneuvers,
                message=message, provenance=provenance, diagnostics=diagnostics)
    rec = res.series
    a_series = np.asarray(rec.mean_a_m, dtype=float)
    a_off = a_series - a_series[0] + (sc.mean0.a_m - ref.a_m)  # the truth's ~20 m averaging bias removed
    prediction = DriftPrediction(model_name, np.asarray(rec.t_s, dtype=float),
                                 np.asarray(rec.true_drift_m, dtype=float), a_off)
    return PlanOutcome(plan=plan, scenario=sc, prediction=prediction)


def galski_strategy(req: PlanRequest) -> PlanOutcome:
    """Galski & Orlando's variable-amplitude law (planner.galski.GalskiController) in closed loop."""
    return closed_loop_law_strategy(req, "galski")


def constant_strategy(req: PlanRequest) -> PlanOutcome:
    """The constant-amplitude law (planner.galski.ConstantAmplitudeController) in closed loop."""
    return closed_loop_law_strategy(req, "constant")


# ==================================================================================================
# kuga
# ==================================================================================================
KUGA_MODEL = ("mean-element model (J2/J2²/J4 secular rates, frozen-eccentricity rotation, orbit-averaged "
              "NRLMSIS drag from the request's profile, luni-solar i/RAAN drift): the planner's own model, "
              "not an independent closed-loop check")


def kuga_strategy(req: PlanRequest) -> PlanOutcome:
    """Open-loop schedule from Kuga's laws (planner.kuga) on the mean-element prediction.

    From the initial state the mean elements are propagated (models.mean_elements, the request's
    profile and satellite) until the ground track D reaches a dead-band boundary moving outwards
    (crossing interpolated between samples). There the decay rate predicted for the coming cycle
    (:func:`planner.kuga_schedule.cycle_decay`) and ξ, ε, the minimum cycle go to ``kuga.select_strategy``: at the east
    (upper, D_max) boundary the optimal (Eq 11), conservative (Eq 18) or relaxed offset; at the west
    boundary the left-boundary law (Eq 40). The semi-major axis is changed to that offset (Δa = offset −
    current offset) by one tangential burn or two (``planner.two_burn``), with the eccentricity pulled
    toward the frozen point (``planner.kuga_schedule.eccentricity_correction``); propellant from the rocket
    equation, the mass and ballistic coefficient updated. Repeated to the horizon. No navigation or execution errors:
    the prediction is the plan's own model (``prediction.model`` says so).
    """
    from models.mean_elements import MeanElementPropagator
    from models.truth import InitialState, default_truth, radius_profile
    from planner import kuga
    from planner.two_burn import single_tangential, two_burn

    sc = build_case(req)
    if sc.profile is None:  # pragma: no cover - build_case(with_profile=True)
        raise InputError("solar_profile: missing")
    ref, track = sc.ref, sc.track
    a_ref = ref.a_m
    lo, hi = sc.band_m
    width = hi - lo
    opts = req.kuga
    prop = default_truth(sc.satellite, sc.epoch, sc.profile, ref)
    ini = InitialState(sc.y0, sc.mean0, track)
    me = MeanElementPropagator(prop, radius_profile(ref, ini, sc.epoch))
    mass = sc.satellite.mass_kg
    me.set_mass(mass)
    t_max_profile = (sc.profile.end - sc.epoch).total_seconds()
    horizon = sc.horizon_s
    step = max(SAMPLE_MIN_S, horizon / MAX_SERIES_POINTS)
    k_gain = kuga.drift_gain_per_s(a_ref)
    period_s = 2.0 * math.pi / ref.u_dot
    lockout_s = max(opts.min_cycle_days * SECONDS_PER_DAY, period_s)  # no burn sooner after the last one
    skip_until = -1.0

    t = 0.0
    x = sc.x0.copy()
    d_now = float(drift_along(track, np.array([0.0]), x[None, :])[0])
    ts: list[float] = [0.0]
    ds: list[float] = [d_now]
    das: list[float] = [float(x[0] - a_ref)]
    maneuvers: list[Maneuver] = []
    cycles: list[dict[str, Any]] = []
    infeasibility: Infeasibility | None = None
    status = PlanStatus.DEGRADED
    limit_hit = False
    while t < horizon - 1e-6 and infeasibility is None:
        t_end = min(horizon, t + CHUNK_S)
        grid = np.arange(t + step, t_end, step)
        grid = np.append(grid[grid < t_end - 1e-6], t_end)
        xs = me.propagate(x, grid, t0_s=t)
        dd = drift_along(track, grid, xs)
        prev = np.concatenate(([d_now], dd[:-1]))
        out = (((dd > hi) & (dd > prev)) | ((dd < lo) & (dd < prev))) & (grid > skip_until)
        if not np.any(out):
            ts.extend(grid.tolist())
            ds.extend(dd.tolist())
            das.extend((xs[:, 0] - a_ref).tolist())
            t, x, d_now = float(grid[-1]), xs[-1].copy(), float(dd[-1])
            continue
        k = int(np.argmax(out))
        ts.extend(grid[:k].tolist())
        ds.extend(dd[:k].tolist())
        das.extend((xs[:k, 0] - a_ref).tolist())
        t_prev = float(grid[k - 1]) if k > 0 else t
        x_prev = xs[k - 1].copy() if k > 0 else x
        d_prev = float(prev[k])
        side = "right" if dd[k] > hi else "left"
        bound = hi if side == "right" else lo
        t_c, x_c, d_c = boundary_crossing(me, track, bound, t_prev, x_prev, d_prev, float(grid[k]), float(dd[k]))

        adot, adot_drag = cycle_decay(me, track, x_c, t_c, t_max_profile, a_ref, width)
        sel = kuga.select_strategy(adot, width, opts.decay_rate_uncertainty, opts.maneuver_accuracy_m, a_ref,
                                   opts.min_cycle_days * SECONDS_PER_DAY, at_left_boundary=side == "left")
        cycle_info: dict[str, Any] = {
            "epoch_s": t_c, "boundary": "east (D_max)" if side == "right" else "west (D_min)",
            "law": sel.strategy, "decay_rate_m_per_day": adot * SECONDS_PER_DAY,
            "drag_decay_rate_m_per_day": adot_drag * SECONDS_PER_DAY, "offset_m": sel.offset_m,
            "guaranteed_cycle_days": None if sel.guaranteed_interval_s is None
            else sel.guaranteed_interval_s / SECONDS_PER_DAY,
            "nominal_cycle_days": sel.optimal.interval_s / SECONDS_PER_DAY,
        }
        cycles.append(cycle_info)
        if not sel.feasible or sel.offset_m is None:
            inf = sel.infeasibility
            infeasibility = Infeasibility(
                constraint=inf.constraint if inf else "kuga_law", epoch_s=t_c,
                shortfall=inf.shortfall if inf else 0.0, unit=inf.unit if inf else "s",
                message=(inf.message if inf else sel.reason) + f" (at {iso_epoch(sc.epoch, t_c).isoformat()})",
            )
            ts.append(t_c)
            ds.append(d_c)
            das.append(float(x_c[0] - a_ref))
            t, x = t_c, x_c
            break
        if len(maneuvers) >= MAX_MANEUVERS:
            limit_hit = True
            break
        a_c = float(x_c[0])
        d_rate = drift_rate(me, track, t_c, x_c)
        delta_a = float(sel.offset_m + d_rate / k_gain)  # L' = -D' becomes K * offset (Kuga Eq 5)
        skip_until = t_c + lockout_s
        if abs(delta_a) < 1e-3:  # nothing to correct (1 mm of a)
            ts.append(t_c)
            ds.append(d_c)
            das.append(float(x_c[0] - a_ref))
            t, x, d_now = t_c, x_c, d_c
            continue
        e_f = frozen_eccentricity(a_c, float(x_c[3]))
        dev = (float(x_c[1]), float(x_c[2] - e_f))
        v = math.sqrt(MU_EARTH / a_c)
        kind, dex, dey = eccentricity_correction(dev, delta_a, a_c, sc.eccentricity_tolerance)
        if kind == "single":
            dv1 = single_tangential(delta_a, a_c, v)
            u1 = math.atan2(dey, dex) if delta_a >= 0.0 else math.atan2(-dey, -dex)
            dv2, u2 = 0.0, (u1 + math.pi) % (2.0 * math.pi)
            u1 %= 2.0 * math.pi
        else:
            tb = two_burn(delta_a, dex, dey, a_c, v)
            dv1, dv2, u1, u2 = tb.dv1_mps, tb.dv2_mps, tb.u1_rad, tb.u2_rad
        p1 = propellant_for_dv(mass, abs(dv1), sc.satellite.isp_s)
        p2 = propellant_for_dv(mass - p1, abs(dv2), sc.satellite.isp_s)
        mass -= p1 + p2
        me.set_mass(mass)
        reason = (f"{sel.strategy} law at the {cycle_info['boundary']} boundary: predicted decay "
                  f"{adot * SECONDS_PER_DAY:.3f} m/day for the cycle, offset {sel.offset_m:.1f} m "
                  f"({'Kuga Eq 40' if side == 'left' else 'Kuga Eqs 11-12/18'}), {kind} burn")
        maneuvers.append(Maneuver(epoch_s=t_c, delta_a_m=delta_a, delta_ex=dex, delta_ey=dey, dv1_mps=dv1,
                                  dv2_mps=dv2, u1_rad=u1, u2_rad=u2, propellant_kg=p1 + p2, reason=reason))
        ts.append(t_c)
        ds.append(d_c)
        das.append(a_c - a_ref)
        x = x_c.copy()
        x[0] += delta_a
        x[1] += dex
        x[2] += dey
        t, d_now = t_c, d_c
        ts.append(t_c)
        ds.append(d_c)
        das.append(float(x[0] - a_ref))

    t_arr, d_arr = np.array(ts), np.array(ds)
    outside = bool(np.any((d_arr > hi + 1.0) | (d_arr < lo - 1.0)))
    laws = sorted({c["law"] for c in cycles})
    if infeasibility is not None:
        status = PlanStatus.INFEASIBLE
        message = f"Kuga's laws cannot keep the track in the band: {infeasibility.message}"
    elif limit_hit:
        status = PlanStatus.LIMIT
        message = f"stopped after {MAX_MANEUVERS} maneuvers"
    else:
        message = (f"analytic schedule, {len(maneuvers)} maneuvers (laws: {', '.join(laws) or 'none needed'}); "
                   "usable, not proven optimal over the horizon")
        if outside:
            message += "; the prediction leaves the band between maneuvers (see prediction)"
    plan = Plan(
        strategy="kuga", status=status, horizon_s=horizon, maneuvers=tuple(maneuvers), message=message,
        infeasibility=infeasibility,
        provenance={
            "solver": {"name": "kuga-analytic (planner.kuga.select_strategy per cycle)", "status": status.value,
                       "iterations": len(cycles)},
            "force_model": prop.force_model.describe(),
            "atmosphere": dict(prop.density.provenance),
        },
        diagnostics={"cycles": cycles, "sample_step_s": step,
                     "kuga_inputs": {"xi": opts.decay_rate_uncertainty, "epsilon_m": opts.maneuver_accuracy_m,
                                     "min_cycle_days": opts.min_cycle_days}},
    )
    prediction = DriftPrediction(KUGA_MODEL, t_arr, d_arr, np.array(das))
    return PlanOutcome(plan=plan, scenario=sc, prediction=prediction)
