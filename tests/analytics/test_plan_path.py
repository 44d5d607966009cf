"""The plan path (issue 15): plans from the caller's state, targeted in the truth, with an honest status.

Outside references: the truth propagator (Cowell J2..J6, NRLMSIS 2.1, Sun and Moon; checked against Orekit in
benchmarks/results/orekit.md) is the judge of every plan here, never the planner's own model; the mean-a drift
rate K = 3 Ω_rel R / (2a) ≈ 8.45 m/day per m (DESIGN.md; Galski Eq 13) sizes the off-reference cases.
"""

from __future__ import annotations

import math

import pytest

from analytics.outcome import PlanOutcome
from analytics.plan_path import honest_status, run_strategy
from analytics.registry import default_registry
from analytics.schema import PlanRequest, VerificationOut
from analytics.targeting import burn_times
from planner.plan import Maneuver, Plan, PlanStatus

U_RATE = 2 * math.pi / 6000.0  # rad/s, a ~100-min orbit


def _request(**extra: object) -> PlanRequest:
    body = {"horizon_days": 60.0, "strategy": "nlp", "deadband": {"min_m": -1000.0, "max_m": 1000.0},
            "solar_profile": {"kind": "preset", "name": "moderate"}, "rehearsal": {"enabled": False}}
    body.update(extra)
    return PlanRequest.model_validate(body)


def test_burn_pair_is_centred_on_the_maneuver_epoch() -> None:
    """The executor's pair (u1, u1 + 180°) has its mid-point within half an orbit of the model's jump time; the
    old rule (first passes after the epoch) put it 3/4 of an orbit late on average."""
    period = 2 * math.pi / U_RATE
    for epoch in (10_000.0, 12_345.0, 50_000.0):
        m = Maneuver(epoch_s=epoch, delta_a_m=100.0, dv1_mps=0.026, dv2_mps=0.026, u1_rad=0.0, u2_rad=math.pi)
        t1, t2 = burn_times(m, 0.3, U_RATE)
        assert t2 - t1 == pytest.approx(period / 2)
        assert abs(0.5 * (t1 + t2) - epoch) <= period / 2 + 1e-6
        assert (0.3 + U_RATE * t1) % (2 * math.pi) == pytest.approx(0.0, abs=1e-9) or \
            (0.3 + U_RATE * t1) % (2 * math.pi) == pytest.approx(2 * math.pi, abs=1e-9)


def test_failed_truth_check_is_never_optimal() -> None:
    """DESIGN.md 'What a plan must mean': a failed verification turns optimal into unverified, naming it."""
    plan = Plan(strategy="nlp", status=PlanStatus.OPTIMAL, horizon_s=86400.0, message="IPOPT Solve_Succeeded")
    failed = VerificationOut(status="failed", method="open-loop truth",
                             message="the truth ground track leaves the band for 3.00 days")
    out = honest_status(PlanOutcome(plan=plan), failed)
    assert out.plan.status == PlanStatus.UNVERIFIED
    assert "3.00 days" in out.plan.message
    passed = VerificationOut(status="passed", method="open-loop truth")
    assert honest_status(PlanOutcome(plan=plan), passed).plan.status == PlanStatus.OPTIMAL


def test_nlp_plan_is_verified_in_the_truth() -> None:
    """Today's bug: the nlp plan said optimal while its own truth check left the band (223 days in a year)."""
    reg = default_registry()
    res = run_strategy(reg.strategies["nlp"], reg.verifier, _request())
    assert res.verification.status == "passed", res.verification.message
    assert res.status == "optimal"
    assert res.verification.summary["time_outside_band_s"] == 0.0
    assert res.count_lower_bound is not None and res.summary.maneuver_count <= max(res.count_lower_bound + 1,
                                                                                   1.1 * res.count_lower_bound)
    # issue 20: the proven minimum-fuel bound (cvxpy, planner.fuel_bound) of the same forecast is reported; the
    # truth-targeted sizes differ from the model's by < 1 %, so the plan sits within that of the bound or above it
    lb = res.summary.propellant_lower_bound_kg
    assert lb is not None and lb > 0.0
    assert res.summary.propellant_kg >= 0.99 * lb


def test_targeting_joined_run_is_the_continuous_truth_of_the_targeted_burns() -> None:
    """The verification reads the targeting's kept arcs joined (each from the state the previous one left at its next
    burn) instead of a fresh run: they must be the same truth as one continuous ``execute`` of the targeted burns
    (an independent integration of the whole horizon, restarted only at the burns): D within 1 m, same burns."""

    import numpy as np

    from analytics.case import build_case
    from analytics.strategies import default_truth
    from analytics.targeting import execute, target_in_truth

    req = _request()
    outcome = default_registry().strategies["nlp"](req)
    sc = build_case(req, with_profile=True)
    prop = default_truth(sc.satellite, sc.epoch, sc.profile, sc.ref)
    ms = sorted(outcome.plan.maneuvers, key=lambda m: m.epoch_s)
    assert ms, "the 60-day plan has burns"
    d_next = [0.0] * len(ms)  # any aim: the test compares two executions of what the targeting kept
    tg = target_in_truth(prop, sc.y0, sc.track, float(sc.mean0.u_rad), ms, d_next, sc.horizon_s, sc.band_m,
                         1e-5, 0.0, e0_dev=sc.e0_dev)
    assert tg.run is not None
    ref = execute(prop, sc.y0, sc.track, float(sc.mean0.u_rad), ms, sc.horizon_s, tg.scales, e0_dev=sc.e0_dev)
    assert [b.t_s for b in tg.run.burns] == [b.t_s for b in ref.burns]
    assert np.array_equal(tg.run.t_s, ref.t_s)
    assert float(np.max(np.abs(tg.run.drift_m - ref.drift_m))) < 1.0
    assert float(np.max(np.abs(tg.run.mean_a_m - ref.mean_a_m))) < 0.05
    assert float(np.max(np.abs(tg.run.e_dev - ref.e_dev))) < 1e-7


def test_plan_starts_from_the_callers_state() -> None:
    """A state whose mean a is 150 m above the reference drifts west ~1.3 km/day (K ≈ 8.45 m/day per m): the plan
    must differ from the on-reference one (a lowering burn first) and still hold the band in the truth. Before,
    the nlp strategy set Ḋ = 0 and returned the identical plan."""
    reg = default_registry()
    on_ref = run_strategy(reg.strategies["nlp"], reg.verifier, _request())
    case_state = on_ref.initial_state
    # the same state with the velocity scaled so that a rises by ~150 m: Δv/v = Δa/(2a)
    k = 1.0 + 150.0 / (2.0 * case_state.mean_semi_major_axis_m)
    st = {"kind": "cartesian", "epoch": case_state.epoch.isoformat(), "frame": "EME2000",
          "position_m": list(case_state.position_m), "velocity_mps": [v * k for v in case_state.velocity_mps]}
    off = run_strategy(reg.strategies["nlp"], reg.verifier, _request(initial_state=st))
    assert off.initial_state.mean_semi_major_axis_m - case_state.mean_semi_major_axis_m == pytest.approx(150.0,
                                                                                                        abs=15.0)
    assert off.maneuvers, "a state 150 m high needs a lowering burn"
    assert off.maneuvers[0].delta_a_m < 0.0
    first_on_ref = on_ref.maneuvers[0].reference_epoch_s if on_ref.maneuvers else -1.0
    assert off.maneuvers[0].reference_epoch_s != pytest.approx(first_on_ref)
    # the truth judges it: optimal only if verified; otherwise unverified with the excess named. Before, this
    # state's 'optimal' plan ran 100+ km out of the band; from the state the truth stays within 2 % of the half band
    assert (off.status in ("optimal", "degraded")) == (off.verification.status == "passed")  # usable iff verified
    if off.verification.status != "passed":
        assert off.status == "unverified"
        assert off.verification.summary["worst_excess_m"] < 0.02 * 1000.0, off.verification.message


def test_constraints_reach_the_planner() -> None:
    """A blackout over the unconstrained plan's first burn moves that burn out of it (ControlProblem.blackouts)."""
    reg = default_registry()
    free = run_strategy(reg.strategies["nlp"], reg.verifier, _request(truth_targeting=False))
    assert free.maneuvers
    t = free.maneuvers[0].reference_epoch
    from datetime import timedelta
    blackout = {"start": (t - timedelta(days=2)).isoformat(), "end": (t + timedelta(days=2)).isoformat()}
    held = run_strategy(reg.strategies["nlp"], reg.verifier,
                        _request(truth_targeting=False, constraints={"blackouts": [blackout]}))
    for m in held.maneuvers:
        assert not (t - timedelta(days=2) < m.reference_epoch < t + timedelta(days=2))


@pytest.mark.parametrize("field, value", [("min_spacing_hours", -1.0), ("max_dv_per_burn_mps", 0.0),
                                          ("decay_uncertainty", 1.5), ("navigation_sigma_m", float("nan"))])
def test_bad_constraint_is_rejected_naming_the_field(field: str, value: float) -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError) as exc:
        _request(constraints={field: value})
    assert field in str(exc.value)


@pytest.mark.parametrize("extra, field", [({"strategy": "galski", "horizon_days": 0.05}, "strategy"),
                                          ({"fuel_budget_kg": 0.0}, "fuel_budget_kg")])
def test_requests_that_failed_in_the_worker_are_rejected_at_admission(extra: dict[str, object], field: str) -> None:
    """Issue 19 finding 7: these were accepted (202) and failed in the worker after the work."""
    from pydantic import ValidationError

    with pytest.raises(ValidationError) as exc:
        _request(**extra)
    assert field in str(exc.value)


def test_second_round_takes_its_initial_rate_from_the_truth_coast() -> None:
    """A state with e = 1.5e-3 at ω = 60° (far from the frozen point): the mean-element Ḋ0 is ~2 m/day off the
    truth's coast, which put the first burn of a one-year plan late enough for the truth to pass the top edge by
    37 m (benchmarks/results/plan_path.md, session 3). The second round's Ḋ0 is refit on the truth's burn-free coast
    (``_coast_rate``); judged by the Cowell truth itself: with it the model's D at the end of a 9-day coast is
    within 3 m of the truth's, where the mean-element Ḋ0 misses by more than 10 m."""
    from dataclasses import replace

    import numpy as np

    from analytics.case import build_case
    from analytics.strategies import _coast_rate, mean_element_model
    from analytics.targeting import SAMPLE_S, _averaged
    from models.elements import Keplerian, cartesian_from_keplerian, keplerian_from_cartesian
    from models.truth import InitialState, default_truth
    from planner.prediction import DriftState, PredictionModel, ddot_profile_from_mean_model, drift_rate_from_mean_model

    on_ref = build_case(_request(horizon_days=12.0), with_profile=True)
    kep = keplerian_from_cartesian(np.asarray(on_ref.y0[:3]), np.asarray(on_ref.y0[3:6]))
    u, w = kep.argp_rad + kep.nu_rad, math.radians(60.0)
    r, v = cartesian_from_keplerian(Keplerian(kep.a_m, 1.5e-3, kep.i_rad, kep.raan_rad, w, (u - w) % (2 * math.pi)))
    st = {"kind": "cartesian", "epoch": on_ref.epoch.isoformat(), "frame": "EME2000", "position_m": list(r),
          "velocity_mps": list(v)}
    sc = build_case(_request(horizon_days=12.0, initial_state=st), with_profile=True)
    assert sc.profile is not None
    prop = default_truth(sc.satellite, sc.epoch, sc.profile, sc.ref)
    mp, _ = mean_element_model(prop, sc.ref)
    ini = InitialState(sc.y0, sc.mean0, sc.track)
    prof = ddot_profile_from_mean_model(mp, ini, np.arange(0.0, 14 * 86400.0, 6 * 3600.0))
    model = PredictionModel.from_reference(sc.ref, prof)
    x0 = DriftState(0.0, sc.drift0_m, drift_rate_from_mean_model(mp, ini), float(sc.mean0.ex), float(sc.mean0.ey))
    period = 2 * math.pi / sc.ref.u_dot
    t = np.arange(0.0, 10 * 86400.0, SAMPLE_S)
    d = _averaged(sc.track, t, prop.stepper(sc.y0, 0.0).states_at(t), period)[0]

    class Run:  # the fields of analytics.targeting.TruthRun that _coast_rate reads
        t_s, drift_m = t, d

    t_first = 9.5 * 86400.0
    v_coast = _coast_rate(Run, model, x0, t_first, period, v_fit_mps=0.0)
    j = int(np.searchsorted(t, t_first - period))
    for rate, tol in ((v_coast, 3.0), (x0.d_dot_mps, None)):
        miss = abs(float(model.predict(replace(x0, d_dot_mps=rate), [], t[j:j + 1]).d_m[0]) - float(d[j]))
        if tol is not None:
            assert miss < tol, (rate * 86400.0, miss)
        else:
            assert miss > 10.0, "the mean-element Ḋ0 should miss on this state (else the test shows nothing)"
    # a coast shorter than a day (a first burn at once) keeps the year-long fit's rate
    assert _coast_rate(Run, model, x0, 0.5 * 86400.0, period, v_fit_mps=1.25e-4) == 1.25e-4


def test_state_inside_the_band_but_within_the_targeting_margin_is_a_legal_start() -> None:
    """A targeted plan keeps a margin inside the band (1 % of the half band, ≥ 7 m: 10 m here). A state 3 m from the
    top with D rising (D'' > 0, Galski Eq 5) is inside the band: the plan must burn at once, not answer infeasible
    (before: 'the initial drift D0 ... is outside [...] by 0.0 m', which broke every chained budget period that
    started where the previous one's arc met the margin). Judged by the truth: the plan holds the band."""
    reg = default_registry()
    st = {"kind": "on_reference", "epoch": "2001-01-01T00:00:00Z", "drift_m": 997.0}
    res = run_strategy(reg.strategies["nlp"], reg.verifier, _request(horizon_days=30.0, initial_state=st))
    assert res.status in ("optimal", "degraded", "unverified"), res.message
    assert res.maneuvers and res.maneuvers[0].reference_epoch_s < 86400.0
    assert res.verification.summary["worst_excess_m"] < 0.02 * 1000.0, res.verification.message


def test_a_failed_identification_leaves_the_first_round_standing(monkeypatch: pytest.MonkeyPatch) -> None:
    """The identification of a truth run can fit a D'' outside DdotProfile's range (a 5-year LTDN plan fitted
    -1.23e-6 m/s²); the InputError then crashed the plan. Now the round is returned as targeted, the error named in
    its provenance, and no second round is planned on the failed fit."""
    import analytics.targeting as targeting
    from models.errors import InputError

    def broken(*args: object, **kwargs: object) -> None:
        raise InputError("ddot_mps2[1503] = -1.229e-06 m/s^2 is outside the allowed range [-1e-06, 1e-06] m/s^2")

    monkeypatch.setattr(targeting, "identify", broken)
    reg = default_registry()
    res = run_strategy(reg.strategies["nlp"], reg.verifier, _request(horizon_days=30.0))
    rounds = res.provenance["truth_targeting"]["rounds"]
    assert len(rounds) == 1 and "outside the allowed range" in rounds[0]["identified_bias"]["error"]
    assert res.status in ("optimal", "unverified") and res.maneuvers
