"""The plan path: case -> strategy -> verification -> result, with the strategies as peers in one registry.

A strategy is a module-level function ``PlanRequest -> PlanOutcome`` (sent to worker processes by name);
the verifier checks the outcome in the truth; :func:`run_strategy` chains them and presents the result
(``analytics.plan_result.present_plan``). The server (``api.service.PlanService``), the command line, the
jobs (``analytics.jobs``) and the benchmarks all come through here.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from pydantic import ValidationError

from analytics.case import Case, build_case
from analytics.outcome import JobFn, PlanOutcome, StrategyFn, VerifierFn
from analytics.plan_result import not_verified, present_plan
from analytics.schema import STRATEGY_NAMES, PlanRequest, PlanResult, RehearsalOut, VerificationOut
from planner.plan import Plan, PlanStatus


@dataclass(frozen=True)
class JobKind:
    name: str
    fn: JobFn
    description: str


def _check_importable(fn: Callable[..., Any], what: str) -> None:
    qual = getattr(fn, "__qualname__", "")
    if not getattr(fn, "__module__", None) or "<locals>" in qual or "<lambda>" in qual:
        raise TypeError(f"{what}: {fn!r} must be a module-level function (it is sent to worker processes by name)")


class Registry:
    """Strategies, job kinds and the closed-loop verifier available to one app."""

    def __init__(self) -> None:
        self.strategies: dict[str, StrategyFn] = {}
        self.job_kinds: dict[str, JobKind] = {}
        self.verifier: VerifierFn | None = None

    def register_strategy(self, name: str, fn: StrategyFn, *, replace: bool = False) -> None:
        if name not in STRATEGY_NAMES:
            raise ValueError(f"strategy name {name!r} is not one of {', '.join(STRATEGY_NAMES)} (schemas.StrategyName)")
        if name in self.strategies and not replace:
            raise ValueError(f"strategy {name!r} is already registered")
        _check_importable(fn, f"strategy {name}")
        self.strategies[name] = fn

    def register_job_kind(self, name: str, fn: JobFn, description: str = "", *, replace: bool = False) -> None:
        if name in self.job_kinds and not replace:
            raise ValueError(f"job kind {name!r} is already registered")
        _check_importable(fn, f"job kind {name}")
        self.job_kinds[name] = JobKind(name, fn, description)

    def set_verifier(self, fn: VerifierFn) -> None:
        _check_importable(fn, "verifier")
        self.verifier = fn

    def load_plugins(self, modules: Sequence[str]) -> None:
        for name in modules:
            mod = importlib.import_module(name)
            reg = getattr(mod, "register", None)
            if not callable(reg):
                raise TypeError(f"plugin {name!r} has no register(registry) function")
            reg(self)


def run_strategy(strategy: StrategyFn, verifier: VerifierFn | None, req: PlanRequest, *,
                 rehearse: bool = True) -> PlanResult:
    """Strategy, then verifier, then the closed-loop rehearsal (when the request asks for it; ``rehearse=False``
    for the period plans of a budget), then presentation; numerical failures become a ``numerical`` plan."""
    wall = time.perf_counter()
    timing: dict[str, float] = {}
    try:
        outcome = strategy(req)
    except (ArithmeticError, RuntimeError) as exc:  # integration failures, overflow: a status, not a crash
        sc = build_case(req, with_profile=False)
        plan = Plan(strategy=req.strategy, status=PlanStatus.NUMERICAL, horizon_s=sc.horizon_s,
                    message=f"numerical failure in the {req.strategy} strategy: {type(exc).__name__}: {exc}")
        outcome = PlanOutcome(plan=plan, scenario=sc)
    sc = outcome.scenario or build_case(req, with_profile=False)
    if req.ltdn_band_min is not None and outcome.plan.status not in (PlanStatus.NUMERICAL, PlanStatus.INVALID_INPUT):
        from analytics.ltdn_plan import ltdn_part

        part = ltdn_part(req, outcome, sc)  # out-of-plane maneuvers beside the in-plane ones
        plan = outcome.plan
        if not part.report.inside_band and plan.status in CLAIMING:
            plan = replace(plan, status=PlanStatus.UNVERIFIED, message=(
                f"unverified: the LTDN leaves its ±{part.report.half_band_min:g} min band in the mean-element model "
                f"({part.report.days_outside_band:.1f} days outside, largest excursion "
                f"{part.report.max_excursion_min:.2f} min); {plan.message}"))
        outcome = replace(outcome, plan=plan, ltdn=part)
        from analytics.ltdn_plan import target_with_node_burns

        outcome = target_with_node_burns(req, outcome, sc)  # the in-plane burns re-aimed with the node burns
    timing["strategy_s"] = time.perf_counter() - wall
    if verifier is None:
        verification = not_verified("no closed-loop verifier is registered in this build "
                                     "(analytics.closed_loop registers one); the prediction is the planner's model")
    else:
        try:
            verification = verifier(req, outcome)
        except (ArithmeticError, RuntimeError) as exc:
            verification = VerificationOut(status="error", method="closed-loop", message=f"{type(exc).__name__}: {exc}")
    timing["verification_s"] = time.perf_counter() - wall - timing["strategy_s"]
    if outcome.ltdn is not None:  # the LTDN block names the truth check when the verification ran it
        from analytics.ltdn_plan import with_truth_check

        outcome = replace(outcome, ltdn=with_truth_check(outcome.ltdn, verification))
    outcome = honest_status(outcome, verification)
    rehearsal = rehearse_outcome(req, outcome, sc) if rehearse else None
    timing["rehearsal_s"] = time.perf_counter() - wall - timing["strategy_s"] - timing["verification_s"]
    timing["total_s"] = time.perf_counter() - wall
    outcome = replace(outcome, provenance={**outcome.provenance, "timing_s": timing})
    try:
        return present_plan(req, outcome, sc, verification, rehearsal)
    except ValidationError as exc:  # a NaN/inf reached a typed field: never returned as a number
        plan = Plan(strategy=req.strategy, status=PlanStatus.NUMERICAL, horizon_s=sc.horizon_s,
                    message=f"the {req.strategy} strategy produced non-finite values: {exc.error_count()} fields")
        return present_plan(req, PlanOutcome(plan=plan, scenario=sc), sc, verification, rehearsal)


CLAIMING = (PlanStatus.OPTIMAL, PlanStatus.DEGRADED)  # statuses that say "this plan is usable"


def rehearse_outcome(req: PlanRequest, outcome: PlanOutcome, sc: Case) -> RehearsalOut:
    """The closed-loop rehearsal (analytics.rehearsal) of a usable plan; failures are a status, not a crash."""
    from analytics.rehearsal import rehearse

    if not req.rehearsal.wanted(req.strategy):
        return RehearsalOut(status="not-run", method="none",
                            message="not requested (rehearsal.enabled; default: on for nlp and milp)")
    if outcome.plan.status in (PlanStatus.INFEASIBLE, PlanStatus.NUMERICAL, PlanStatus.INVALID_INPUT):
        return RehearsalOut(status="not-run", method="none", message=f"the plan is {outcome.plan.status.value}")
    try:
        return rehearse(req, sc)
    except (ArithmeticError, RuntimeError) as exc:
        return RehearsalOut(status="error", method="closed loop", message=f"{type(exc).__name__}: {exc}")


def honest_status(outcome: PlanOutcome, verification: VerificationOut) -> PlanOutcome:
    """A plan whose truth verification failed is never ``optimal`` (nor ``degraded``, "usable"): it becomes
    ``unverified`` and its message says where and by how much (DESIGN.md, "What a plan must mean")."""
    plan = outcome.plan
    if verification.status != "failed" or plan.status not in CLAIMING:
        return outcome
    msg = (f"unverified: the {plan.status.value} solution of the planner's model fails its truth check "
           f"({verification.message}); {plan.message}")
    return replace(outcome, plan=replace(plan, status=PlanStatus.UNVERIFIED, message=msg))


def execute_plan(strategy: StrategyFn, verifier: VerifierFn | None, request_json: str) -> dict[str, Any]:
    """Worker entry point of ``POST /v1/plans``: JSON in, JSON out."""
    req = PlanRequest.model_validate_json(request_json)
    return run_strategy(strategy, verifier, req).model_dump(mode="json")
