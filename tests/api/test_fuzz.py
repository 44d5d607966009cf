"""Schemathesis against the service's own OpenAPI schema, in-process (ASGI): every operation fuzzed with
positive (schema-valid) and negative (schema-violating) requests, each response checked by schemathesis'
built-in checks -- no 5xx (``not_a_server_error``), documented status codes, content types and headers,
bodies valid against the declared response schemas (``response_schema_conformance``), and schema-violating
requests rejected (``negative_data_rejection``). At least ``MIN_REQUESTS`` requests in total are sent.

Source: schemathesis documentation, "Python API" / ``schemathesis.openapi.from_asgi`` and
``APIOperation.as_strategy`` (https://schemathesis.readthedocs.io/en/stable/); checks from
``schemathesis.checks`` / ``schemathesis.specs.openapi.checks``.

Keeping it cheap (the machine has 2 cores):

* The app has low limits (horizon 20 days, budget 1 year, 64 KiB bodies) and one worker process, and
  the schema used for generation carries those limits as bounds (:func:`_within_server_limits`), so
  positive cases reach the planner instead of stopping at "beyond this server's limit". Plans run for
  real: ``kuga`` is the real analytic planner (about 0.2 s for a short horizon); ``nlp`` and ``milp``
  are :func:`fuzz_scenario_strategy`, which resolves the whole request into physics (satellite,
  reference orbit, solar profile, initial mean state -- every model-level input check the real
  planners pass through) and returns an empty ``degraded`` plan labelled as a stub. No closed-loop
  verifier (the truth propagation is what costs).
* Budget and comparison jobs are :func:`fuzz_budget_job` / :func:`fuzz_comparison_job`: they re-validate
  the stored request in the worker and return at once, so the job queue never backs up behind a
  multi-year budget; the HTTP side (validation, limits, idempotency, storage, job records) is the real one.
* Each operation also gets cases whose path parameter is a stored plan or job, so the 200 answers of
  ``GET /v1/plans/{id}``, ``/report``, ``/opm`` and ``/v1/jobs/{id}`` are checked against the schema too.

``positive_data_acceptance`` is excluded: schema-valid bodies are legitimately refused with 422 by
cross-field rules (profile coverage, dead-band order, drift inside the band, server limits) that
JSON Schema cannot state. With ``TRACKKEEPER_CI=1`` Hypothesis is derandomized (tests/conftest.py).

What it found when first run (all fixed in api/schemas.py and api/server.py): a body that is not UTF-8
got FastAPI's undocumented 400; the report/OPM routes documented their 404/422 bodies as ``text/html``;
``kind`` of every tagged union was optional in the schema but required by the server; a default
``P = 9`` with a given ``Q <= 9`` and a default ``max_m`` below a given ``min_m`` were accepted, stored
in the request and rejected again in the worker (500); a denormal ``horizon_days`` overflowed the
budget's period count (500).
"""

from __future__ import annotations

import collections
import copy
import json
from collections.abc import Iterator
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.checks import CHECKS, load_all_checks
from schemathesis.core.result import Ok

from analytics.case import build_case as build_scenario
from analytics.outcome import PlanOutcome
from analytics.plan_path import Registry
from analytics.strategies import kuga_strategy
from api.jobs import JobContext
from api.schemas import BudgetRequest, ComparisonRequest, PlanRequest
from api.server import create_app
from api.settings import Settings
from planner.plan import Plan, PlanStatus

MIN_REQUESTS = 1000
# examples per operation: (positive, negative, positive with a stored id in the path). The path-only
# operations have no negative cases: any string is a valid id (an unknown one is a documented 404).
EXAMPLES: dict[str, tuple[int, int, int]] = {
    "POST /v1/plans": (200, 150, 0),
    "POST /v1/budgets": (120, 100, 0),
    "POST /v1/comparisons": (120, 100, 0),
    "GET /v1/plans": (70, 60, 0),
    "GET /v1/plans/{plan_id}": (40, 0, 4),
    "GET /v1/plans/{plan_id}/report": (30, 0, 4),
    "GET /v1/plans/{plan_id}/opm": (30, 0, 4),
    "GET /v1/jobs/{job_id}": (40, 0, 3),
    "DELETE /v1/jobs/{job_id}": (20, 0, 3),  # issue 19: cancel (404 unknown, 409 already finished)
    "GET /v1/jobs/{job_id}/fan.png": (10, 0, 3),  # issue 20: a Monte Carlo budget's fan chart (404 otherwise)
    "GET /v1/jobs/{job_id}/report": (10, 0, 3),
    "GET /healthz": (5, 0, 0),
}


# --------------------------------------------------------------------------------------------------
# the cheap registry (module-level functions: the worker imports them by name)
# --------------------------------------------------------------------------------------------------
def fuzz_scenario_strategy(req: PlanRequest) -> PlanOutcome:
    """The request resolved into physics exactly as the real planners do, then an empty plan (a stub)."""
    sc = build_scenario(req, with_profile=True)
    plan = Plan(strategy=req.strategy, status=PlanStatus.DEGRADED, horizon_s=sc.horizon_s,
                message=f"fuzz stub of the {req.strategy} strategy: scenario resolved, no maneuvers planned")
    return PlanOutcome(plan=plan, scenario=sc)


def fuzz_budget_job(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    req = BudgetRequest.model_validate(inputs["request"])
    ctx.progress(1.0, "fuzz stub")
    return {"kind": "budget", "stub": True, "years": req.years, "strategy": req.scenario.strategy}


def fuzz_comparison_job(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    req = ComparisonRequest.model_validate(inputs["request"])
    ctx.progress(1.0, "fuzz stub")
    return {"kind": "comparison", "stub": True, "rows": [{"strategy": s} for s in req.strategies]}


def fuzz_registry() -> Registry:
    reg = Registry()
    reg.register_strategy("kuga", kuga_strategy)
    reg.register_strategy("nlp", fuzz_scenario_strategy)
    reg.register_strategy("milp", fuzz_scenario_strategy)
    reg.register_job_kind("budget", fuzz_budget_job, "fuzz stub")
    reg.register_job_kind("comparison", fuzz_comparison_job, "fuzz stub")
    return reg


class _NoLifespan:
    """The app for schemathesis' ASGI client without its lifespan: the test starts and stops the service
    itself (schemathesis would otherwise keep the app started until the interpreter exits)."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] == "lifespan":
            raise RuntimeError("lifespan handled by the test")  # before any receive: "no lifespan support"
        await self.app(scope, receive, send)


LIMITS = {"max_horizon_days": 20.0, "max_budget_years": 1, "max_monte_carlo_samples": 200,
          "body_limit_bytes": 64 * 1024}


def _within_server_limits(raw: dict[str, Any]) -> dict[str, Any]:
    """The served schema with this server's limits as schema bounds (positive cases then fit them) and the
    defaults that exceed them made required (an omitted horizon means 365 days, beyond the limit)."""
    spec = copy.deepcopy(raw)
    comps = spec["components"]["schemas"]
    for model, prop, limit in (("PlanRequest", "horizon_days", LIMITS["max_horizon_days"]),
                               ("BudgetRequest", "years", LIMITS["max_budget_years"])):
        field = comps[model]["properties"][prop]
        assert field["maximum"] > limit  # the schema's own bound is the absolute one
        field["maximum"] = float(limit)
        field.pop("default", None)
        comps[model].setdefault("required", []).append(prop)
    # a budget's omitted scenario is the default plan request, whose 365-day horizon is beyond the limit; its
    # samples are bounded by this server's Monte Carlo limit (86 and 17 of 150 random budget bodies hit these)
    comps["BudgetRequest"]["required"] = [*comps["BudgetRequest"].get("required", []), "scenario"]
    samples = comps["BudgetRequest"]["properties"]["samples"]
    assert samples["maximum"] > LIMITS["max_monte_carlo_samples"]
    samples["maximum"] = LIMITS["max_monte_carlo_samples"]
    # a negative case one item past a list's bound must still fit the body limit, else it is answered 413
    # (too large), which schemathesis does not count as rejecting the data: bound the interval lists at 100
    for prop in ("windows", "blackouts"):
        field = comps["PlanConstraints"]["properties"][prop]
        for variant in [field, *field.get("anyOf", [])]:
            if "maxItems" in variant:
                variant["maxItems"] = min(int(variant["maxItems"]), 100)
    return spec


@pytest.fixture(scope="module")
def fuzz_app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    cfg = Settings(data_dir=tmp_path_factory.mktemp("fuzz"), workers=1, plan_timeout_s=120.0,
                   **LIMITS)  # type: ignore[arg-type]
    app = create_app(cfg, fuzz_registry())
    svc = app.state.service
    svc.start()
    try:
        yield app
    finally:
        svc.stop()


def test_fuzz_every_operation(fuzz_app: Any, record_property: Any) -> None:
    wrapped = _NoLifespan(fuzz_app)
    served = schemathesis.openapi.from_asgi("/openapi.json", wrapped)  # the schema the app serves
    schema = schemathesis.openapi.from_dict(_within_server_limits(served.raw_schema))
    schema.app = wrapped  # requests go to the app in-process (schemathesis' ASGI transport)
    load_all_checks()
    excluded = CHECKS.get_by_names(["positive_data_acceptance"])

    results = list(schema.get_all_operations())
    assert all(isinstance(r, Ok) for r in results), [r for r in results if not isinstance(r, Ok)]  # schema valid
    ops = {f"{r.ok().method.upper()} {r.ok().path}": r.ok() for r in results if isinstance(r, Ok)}
    assert set(ops) == set(EXAMPLES), sorted(ops)  # every operation of the API is fuzzed
    ids = _seed(wrapped)
    counts: collections.Counter[tuple[str, int]] = collections.Counter()
    for label, (n_pos, n_neg, n_ids) in EXAMPLES.items():
        op = ops[label]
        _fuzz(label, op.as_strategy(generation_mode=GenerationMode.POSITIVE), n_pos, counts, excluded)
        _fuzz(label, op.as_strategy(generation_mode=GenerationMode.NEGATIVE), n_neg, counts, excluded)
        if n_ids:
            name = "plan_id" if "{plan_id}" in op.path else "job_id"
            _fuzz(label, st.sampled_from(ids[name]).flatmap(_with_path_parameter(op, name)), n_ids, counts, excluded)

    total = sum(counts.values())
    by_op: dict[str, dict[int, int]] = collections.defaultdict(dict)
    for (label, code), n in sorted(counts.items()):
        by_op[label][code] = n
    print(f"\nschemathesis {schemathesis.__version__}: {total} requests, statuses per operation:")
    for label, codes in by_op.items():
        print(f"  {label:32s} {sum(codes.values()):5d}  {json.dumps(codes)}")
    record_property("fuzz_requests", total)
    record_property("fuzz_statuses", json.dumps({k: v for k, v in by_op.items()}))
    assert not [k for k in counts if k[1] >= 500], by_op  # also checked per response by not_a_server_error
    assert counts[("POST /v1/plans", 201)] >= 20, by_op  # the fuzz reached the planner, not only validation
    # the fuzz reached the budget and comparison machinery too, not only their validation
    assert counts[("POST /v1/budgets", 202)] >= 3 and counts[("POST /v1/comparisons", 202)] >= 10, by_op
    assert total >= MIN_REQUESTS, by_op


def _with_path_parameter(op: Any, name: str) -> Any:
    def cases(value: str) -> Any:
        return op.as_strategy(generation_mode=GenerationMode.POSITIVE, path_parameters={name: value})

    return cases


def _fuzz(label: str, strategy: Any, n: int, counts: collections.Counter[tuple[str, int]],
          excluded: list[Any]) -> None:
    """Up to ``n`` cases of ``strategy``, each sent to the app and validated by schemathesis' checks."""
    if n <= 0:
        return

    @settings(max_examples=n, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(case=strategy)
    def run(case: Any) -> None:
        response = case.call()
        counts[(label, response.status_code)] += 1
        case.validate_response(response, excluded_checks=excluded)

    run()


def _seed(app: Any) -> dict[str, list[str]]:
    from schemathesis.python.asgi import get_client

    """Stored resources for the path parameters: a real kuga plan with maneuvers, an infeasible one (fuel
    budget), a stub plan, a budget job and a comparison job; plus ids that do not exist."""
    on_edge = {"kind": "on_reference", "drift_m": 3500.0}  # near the east edge of ±3900 m: an early burn
    plans: list[dict[str, Any]] = [{"horizon_days": 20.0, "initial_state": on_edge},
                                   {"horizon_days": 20.0, "fuel_budget_kg": 0.001, "initial_state": on_edge},
                                   {"horizon_days": 5.0, "strategy": "nlp"}]
    jobs: list[tuple[str, dict[str, Any]]] = [
        ("/v1/budgets", {"years": 0.5, "scenario": {"horizon_days": 20.0}}),
        ("/v1/comparisons", {"scenario": {"horizon_days": 5.0}, "strategies": ["kuga", "milp"]})]
    ids: dict[str, list[str]] = {"plan_id": ["pln_0000"], "job_id": ["job_0000"]}
    with get_client(app) as c:
        for body in plans:
            r = c.post("/v1/plans", json=body)
            assert r.status_code == 201, r.text
            ids["plan_id"].append(r.json()["id"])
        assert any(m for m in (c.get(f"/v1/plans/{i}").json().get("maneuvers") for i in ids["plan_id"][1:]))
        for url, body in jobs:
            r = c.post(url, json=body)
            assert r.status_code == 202, r.text
            ids["job_id"].append(r.json()["id"])
    return ids
