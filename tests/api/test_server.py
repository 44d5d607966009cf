"""The HTTP API in-process (FastAPI TestClient): every endpoint, body limit, bearer token, idempotency,
pagination, the HTML report and the CCSDS OPM. The bad-input catalogue (422 naming the field, the value
and the allowed range; nothing stored) is tests/api/test_bad_inputs.py."""

from __future__ import annotations

import base64
import json
import math
import re
import sqlite3
import time
from collections.abc import Iterator
from datetime import date, timedelta
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from analytics.case import Case as Scenario
from analytics.case import build_case as build_scenario
from analytics.outcome import PlanOutcome
from analytics.plan_path import Registry, run_strategy
from analytics.registry import default_registry
from api.opm import validate_opm
from api.schemas import PlanRequest
from api.server import create_app
from api.service import plan_local
from api.settings import Settings
from api.storage import Storage, StorageError
from planner.plan import Plan, PlanStatus

SHORT = {"horizon_days": 45.0}  # ~1 s of planning: one or two maneuvers on the moderate profile
TOKEN = "s3cret-token-for-tests"


def _inline_days(start: date, n: int, f107: float = 150.0, ap: float = 12.0) -> list[dict[str, Any]]:
    return [{"date": (start + timedelta(days=k)).isoformat(), "f107_sfu": f107 + 20.0 * math.sin(k / 4.3), "ap": ap}
            for k in range(n)]


def _registry_without_closed_loop_laws() -> Registry:
    """The default registry minus ``galski``/``constant`` (year-long closed loops, tests/api/test_strategies.py
    covers them): the "strategy not available in this build" paths are tested with a real registry."""
    reg = default_registry()
    for name in ("galski", "constant"):
        reg.strategies.pop(name, None)
    return reg


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    d = tmp_path_factory.mktemp("api")
    app = create_app(Settings(data_dir=d, workers=1, max_horizon_days=400.0, max_budget_years=3,
                              body_limit_bytes=256 * 1024), _registry_without_closed_loop_laws())
    with TestClient(app) as c:
        yield c


@pytest.fixture(scope="module")
def plan(client: TestClient) -> dict[str, Any]:
    r = client.post("/v1/plans", json=SHORT)
    assert r.status_code == 201, r.text
    body: dict[str, Any] = r.json()
    return body


def _count_plans(client: TestClient) -> int:
    n: int = client.get("/v1/plans?limit=1").json()["total"]
    return n


# ---------------------------------------------------------------------------------------------------
# health and docs
# ---------------------------------------------------------------------------------------------------
def test_healthz_lists_strategies_and_limits(client: TestClient) -> None:
    h = client.get("/healthz").json()
    assert h["status"] == "ok" and h["database"] == "ok"
    assert h["strategies_available"] == ["kuga", "milp", "nlp"]
    assert set(h["strategies_unavailable"]) == {"galski", "constant"}  # removed from this test's registry
    assert {"budget", "comparison"} <= set(h["job_kinds"])
    assert h["limits"]["max_horizon_days"] == 400.0 and h["auth_required_for_writes"] is False


def test_openapi_and_docs(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    for path in ("/v1/plans", "/v1/plans/{plan_id}", "/v1/plans/{plan_id}/report", "/v1/plans/{plan_id}/opm",
                 "/v1/budgets", "/v1/comparisons", "/v1/jobs/{job_id}", "/healthz"):
        assert path in spec["paths"], path
    mass = spec["components"]["schemas"]["SatelliteParameters"]["properties"]["mass_kg"]
    assert mass["minimum"] == 1.0 and mass["x-unit"] == "kg"
    assert client.get("/docs").status_code == 200


# ---------------------------------------------------------------------------------------------------
# plans
# ---------------------------------------------------------------------------------------------------
def test_plan_created_with_prediction_and_provenance(client: TestClient, plan: dict[str, Any]) -> None:
    assert plan["id"].startswith("pln_") and plan["strategy"] == "kuga"
    # analytic schedule: usable, not proven optimal -- unless its truth check failed, then it says so
    assert plan["status"] == ("degraded" if plan["verification"]["status"] == "passed" else "unverified")
    s = plan["summary"]
    assert s["maneuver_count"] == len(plan["maneuvers"]) >= 1
    # 1 m of Δa costs ≈ 0.522 mm/s (DESIGN.md): the ΔV must follow Δa
    assert s["total_dv_mps"] == pytest.approx(0.522e-3 * sum(abs(m["delta_a_m"]) for m in plan["maneuvers"]),
                                              rel=0.02)
    assert s["final_mass_kg"] == pytest.approx(s["initial_mass_kg"] - s["propellant_kg"])
    first = plan["maneuvers"][0]
    assert first["delta_a_m"] > 0 and first["burns"] and first["burns"][0]["duration_s"] > 0
    pred = plan["prediction"]
    assert pred["inside_band"] is True and -5001.0 <= pred["min_drift_m"] <= pred["max_drift_m"] <= 5001.0
    ver = plan["verification"]  # the plan's burns re-run open-loop in the truth simulator
    assert ver["status"] in ("passed", "failed") and ver["method"].startswith("open-loop truth")
    assert (ver["status"] == "passed") == (ver["summary"]["time_outside_band_s"] == 0.0)
    assert ver["summary"]["burns"] >= s["maneuver_count"]
    prov = plan["provenance"]
    assert {"versions", "space_weather", "atmosphere", "solver", "random_seed", "request_sha256"} <= set(prov)
    assert prov["atmosphere"]["model"].startswith("NRLMSIS")
    assert prov["space_weather"]["f107"]["synthetic"] > 0
    got = client.get(plan["links"]["self"])
    assert got.status_code == 200 and got.json()["maneuvers"] == plan["maneuvers"]


def test_plan_with_inline_predicted_profile_counts_predicted_inputs(client: TestClient) -> None:
    body = {"horizon_days": 30.0, "initial_state": {"kind": "on_reference", "epoch": "2030-03-01T06:00:00Z"},
            "solar_profile": {"kind": "inline", "name": "forecast", "days": _inline_days(date(2030, 3, 1), 34)}}
    r = client.post("/v1/plans", json=body)
    assert r.status_code == 201, r.text
    sw = r.json()["provenance"]["space_weather"]
    assert sw["f107"]["predicted"] == sw["n_days"] > 0 and sw["source"].startswith("inline")


def test_plan_from_cartesian_state_and_fuel_budget_infeasible(client: TestClient, plan: dict[str, Any]) -> None:
    st = plan["initial_state"]
    body = {**SHORT, "fuel_budget_kg": 0.01,
            "initial_state": {"kind": "cartesian", "epoch": st["epoch"], "position_m": st["position_m"],
                              "velocity_mps": st["velocity_mps"]}}
    r = client.post("/v1/plans", json=body)
    assert r.status_code == 201, r.text
    p = r.json()
    assert p["status"] == "infeasible"  # infeasible is a result, not a crash
    assert p["infeasibility"]["constraint"] == "fuel_budget" and p["infeasibility"]["unit"] == "kg"
    assert p["summary"]["fuel_remaining_kg"] < 0
    assert abs(p["initial_state"]["drift_m"]) < 1e-6


def test_get_unknown_plan_and_job_404(client: TestClient) -> None:
    for url in ("/v1/plans/pln_0000", "/v1/plans/nope/report", "/v1/plans/nope/opm", "/v1/jobs/job_0000"):
        r = client.get(url)
        assert r.status_code == 404 and r.json()["error"] == "not_found", url


def test_pagination(client: TestClient, plan: dict[str, Any]) -> None:
    for _ in range(2):
        assert client.post("/v1/plans", json={"horizon_days": 5.0}).status_code == 201
    total = _count_plans(client)
    assert total >= 3
    page1 = client.get("/v1/plans?limit=2").json()
    assert len(page1["items"]) == 2 and page1["total"] == total and page1["next"] == "/v1/plans?limit=2&offset=2"
    page2 = client.get(page1["next"]).json()
    ids = [i["id"] for i in page1["items"]] + [i["id"] for i in page2["items"]]
    assert len(set(ids)) == len(ids)
    assert client.get(f"/v1/plans?limit=2&offset={total}").json()["items"] == []
    assert client.get("/v1/plans?limit=0").status_code == 422
    assert client.get("/v1/plans?limit=101").json()["detail"][0]["field"] == "limit"


def test_report_is_self_contained_html_with_plot_and_table(client: TestClient, plan: dict[str, Any]) -> None:
    r = client.get(plan["links"]["report"])
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    html = r.text
    m = re.search(r'<img id="drift-plot"[^>]*src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert m is not None
    assert base64.b64decode(m.group(1))[:8] == b"\x89PNG\r\n\x1a\n"
    table = html[html.index('<table id="maneuvers">'):]
    table = table[:table.index("</table>")]
    assert table.count("<tr>") == 1 + len(plan["maneuvers"])  # header + one row per maneuver
    assert "propellant" in html and plan["id"] in html
    assert "<script" not in html and "http://" not in html and "https://" not in html  # nothing external


def test_opm_validates_and_lists_every_burn(client: TestClient, plan: dict[str, Any]) -> None:
    r = client.get(plan["links"]["opm"])
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    text = r.text
    assert validate_opm(text) == []
    burns = [b for m in plan["maneuvers"] for b in m["burns"]]
    assert text.count("MAN_EPOCH_IGNITION") == len(burns) >= 1
    assert text.startswith("CCSDS_OPM_VERS       = 3.0")
    dv2 = [float(v) for v in re.findall(r"^MAN_DV_2\s+= (\S+) \[km/s\]$", text, re.M)]
    assert dv2 == pytest.approx([b["dv_mps"] / 1e3 for b in burns], rel=1e-6)
    # independent reader (ccsds-ndm, GPL; not a dependency): parses it when installed
    ndm = pytest.importorskip("ccsds_ndm.ndm_io")
    opm = ndm.NdmIo().from_string(text)
    assert len(opm.body.segment.data.maneuver_parameters) == len(burns)


def test_opm_validator_catches_broken_messages(plan: dict[str, Any], client: TestClient) -> None:
    text = client.get(plan["links"]["opm"]).text
    broken = {
        "missing mandatory": text.replace("ORIGINATOR", "ORIGINATOR_X"),
        "out of order": text.replace("OBJECT_NAME", "TMP_A").replace("OBJECT_ID", "OBJECT_NAME")
        .replace("TMP_A", "OBJECT_ID"),
        "mass gained": re.sub(r"MAN_DELTA_MASS(\s+)= -", r"MAN_DELTA_MASS\1= ", text, count=1),
        "not finite": re.sub(r"^X(\s+)= \S+", r"X\1= NaN", text, count=1, flags=re.M),
        "wrong unit": text.replace("[km/s]", "[m/s]", 1),
        "bad epoch": re.sub(r"^EPOCH(\s+)= \S+", r"EPOCH\1= yesterday", text, count=1, flags=re.M),
        "no version": text.split("\n", 1)[1],
    }
    for what, t in broken.items():
        assert validate_opm(t), what


# ---------------------------------------------------------------------------------------------------
# bad input: the catalogue is tests/api/test_bad_inputs.py (one table); here the body-limit details
# ---------------------------------------------------------------------------------------------------
def _params(**kw: Any) -> dict[str, Any]:
    return {"kind": "parameters", "name": "sat", "mass_kg": 1000.0, "drag_area_m2": 10.0, "isp_s": 220.0,
            "thrust_n": 1.0, **kw}


_D0 = date(2001, 1, 1)
def test_oversized_body_is_413(client: TestClient) -> None:
    big = json.dumps({"horizon_days": 1.0, "pad": "x" * (300 * 1024)}).encode()
    r = client.post("/v1/plans", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and r.json()["error"] == "payload_too_large"

    def chunks() -> Iterator[bytes]:  # streamed, no Content-Length: counted while read
        yield b'{"horizon_days": 1.0, "pad": "'
        for _ in range(40):
            yield b"y" * 8192
        yield b'"}'

    r = client.post("/v1/plans", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413


# ---------------------------------------------------------------------------------------------------
# idempotency
# ---------------------------------------------------------------------------------------------------
def test_idempotency_key_replays_and_rejects_reuse(client: TestClient) -> None:
    h = {"Idempotency-Key": "plan-key-1"}
    r1 = client.post("/v1/plans", json={"horizon_days": 6.0}, headers=h)
    assert r1.status_code == 201
    n = _count_plans(client)
    r2 = client.post("/v1/plans", json={"horizon_days": 6.0}, headers=h)
    assert r2.status_code == 201 and r2.headers["Idempotent-Replayed"] == "true"
    assert r2.json()["id"] == r1.json()["id"] and _count_plans(client) == n
    r3 = client.post("/v1/plans", json={"horizon_days": 7.0}, headers=h)
    assert r3.status_code == 422 and r3.json()["detail"][0]["field"] == "Idempotency-Key"
    assert _count_plans(client) == n
    bad = client.post("/v1/plans", json={"horizon_days": 6.0}, headers={"Idempotency-Key": "x" * 300})
    assert bad.status_code == 422 and bad.json()["detail"][0]["field"] == "Idempotency-Key"


# ---------------------------------------------------------------------------------------------------
# jobs
# ---------------------------------------------------------------------------------------------------
def _wait(client: TestClient, url: str, timeout_s: float = 60.0) -> dict[str, Any]:
    t0 = time.monotonic()
    while True:
        j: dict[str, Any] = client.get(url).json()
        if j["status"] in ("succeeded", "failed", "interrupted") or time.monotonic() - t0 > timeout_s:
            return j
        time.sleep(0.2)


def test_budget_job_runs_in_a_worker_with_progress(client: TestClient) -> None:
    h = {"Idempotency-Key": "budget-1"}
    body = {"years": 0.25, "scenario": {"horizon_days": 46.0}}
    r = client.post("/v1/budgets", json=body, headers=h)
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["status"] in ("queued", "running") and r.headers["Location"] == job["links"]["self"]
    again = client.post("/v1/budgets", json=body, headers=h)
    assert again.status_code == 202 and again.json()["id"] == job["id"]
    done = _wait(client, job["links"]["self"])
    assert done["status"] == "succeeded", done
    assert done["progress"] == 1.0 and done["attempts"] == 1 and done["started"] and done["finished"]
    res = done["result"]
    assert len(res["periods"]) == 2 and res["periods"][1]["days"] == pytest.approx(0.25 * 365.25 - 46.0)
    assert res["total_propellant_kg"] == pytest.approx(sum(p["propellant_kg"] for p in res["periods"]))
    assert res["final_mass_kg"] == pytest.approx(1450.0 - res["total_propellant_kg"])
    assert res["periods"][1]["mass_start_kg"] == pytest.approx(res["periods"][0]["mass_end_kg"])


def test_monte_carlo_budget_job_percentiles_fan_chart_and_report(client: TestClient) -> None:
    """samples >= 1: the Monte Carlo budget (analytics.budget) of any strategy (galski is not registered as a plan
    strategy here: the fast model's law needs none), deterministic for a seed, with its fan chart and report."""
    body = {"years": 0.1, "samples": 12, "seed": 5, "strategy": "galski",
            "scenario": {"deadband": {"min_m": -500.0, "max_m": 500.0}}}
    jobs = [client.post("/v1/budgets", json=body, headers={"Idempotency-Key": f"mc-{k}"}).json() for k in range(2)]
    done = [_wait(client, j["links"]["self"], 120.0) for j in jobs]
    assert all(d["status"] == "succeeded" for d in done), done
    res = done[0]["result"]
    assert res["method"] == "monte_carlo" and res["samples"] == 12 and res["strategy"] == "galski"
    for key in ("propellant_kg", "dv_mps", "maneuvers"):
        p = res[key]
        assert 0.0 < p["p50"] <= p["p90"] <= p["p99"]
        assert {"p50", "p90", "p99"} <= set(res["per_year"][0][key])
    assert 0.0 <= res["probability_outside_band"] <= 1.0 and res["expected_days_outside_band"] >= 0.0
    unc = res["provenance"]["uncertainty"]
    assert unc["drag_area_cd_sigma_pct"] == 10.0 and unc["isp_sigma_pct"] == 3.0 and unc["geomagnetic_storms"]
    assert res["settings"]["satellite"]["name"] == "cbers" and res["settings"]["deadband_m"] == 500.0
    # the same seed, another job: the same figures
    assert done[1]["result"]["propellant_kg"] == res["propellant_kg"]
    assert done[1]["result"]["maneuvers"] == res["maneuvers"]
    png = client.get(res["links"]["fan_chart"])
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content[:8] == b"\x89PNG\r\n\x1a\n"
    page = client.get(f"/v1/jobs/{jobs[0]['id']}/report")
    assert page.status_code == 200 and "fan-chart" in page.text and "Probability of leaving the band" in page.text
    assert client.get("/v1/jobs/job_nonexistent/fan.png").status_code == 404


def test_budget_limits(client: TestClient) -> None:
    r = client.post("/v1/budgets", json={"years": 5.0})
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "years"
    r = client.post("/v1/budgets", json={"years": 1.0, "scenario": {"strategy": "galski"}})
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "scenario.strategy"
    r = client.post("/v1/budgets", json={"years": 1.0, "scenario": {"horizon_days": 30.0, "solar_profile": {
        "kind": "inline", "days": _inline_days(_D0, 40)}}})
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "years"  # profile does not cover the budget


def test_comparison_job(client: TestClient) -> None:
    r = client.post("/v1/comparisons", json={"scenario": {"horizon_days": 20.0}, "strategies": ["kuga"]})
    assert r.status_code == 202, r.text
    done = _wait(client, r.json()["links"]["self"])
    assert done["status"] == "succeeded", done
    assert [row["strategy"] for row in done["result"]["rows"]] == ["kuga"]
    r = client.post("/v1/comparisons", json={"strategies": ["kuga", "constant"]})
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "strategies.1"
    r = client.post("/v1/comparisons", json={"strategies": ["kuga", "kuga"]})
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "strategies"


# ---------------------------------------------------------------------------------------------------
# bearer token
# ---------------------------------------------------------------------------------------------------
def test_bearer_token_guards_every_write_and_read(tmp_path: Path) -> None:
    """Issue 19 finding 9: with a token set every read was open (plan ids, plans, reports, OPMs, job results)
    and the token was not in the OpenAPI securitySchemes. Now reads need the token or the read token."""
    app = create_app(Settings(data_dir=tmp_path, workers=1, token=TOKEN,  # type: ignore[arg-type]
                              read_token="read-only-token"))  # type: ignore[arg-type]
    with TestClient(app) as c:
        writes = [("/v1/plans", {"horizon_days": 2.0}), ("/v1/budgets", {"years": 0.01}),
                  ("/v1/comparisons", {"scenario": {"horizon_days": 2.0}})]
        for url, body in writes:
            r = c.post(url, json=body)
            assert r.status_code == 401 and r.headers["WWW-Authenticate"].startswith("Bearer"), url
            r = c.post(url, json=body, headers={"Authorization": "Bearer wrong"})
            assert r.status_code == 403, url
            r = c.post(url, json=body, headers={"Authorization": f"Basic {TOKEN}"})
            assert r.status_code == 403, url
        assert c.post("/v1/plans", json={"horizon_days": -1.0}).status_code == 401  # auth before validation
        r = c.post("/v1/budgets", json={"years": 0.01}, headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 202
        assert c.get("/healthz").json()["auth_required_for_writes"] is True  # liveness stays open
        job_url = r.json()["links"]["self"]
        for url in ("/v1/plans", "/v1/plans/pln_x", "/v1/plans/pln_x/report", "/v1/plans/pln_x/opm", job_url):
            assert c.get(url).status_code == 401, url
            assert c.get(url, headers={"Authorization": "Bearer wrong"}).status_code == 403, url
        for tok in (TOKEN, "read-only-token"):
            assert c.get("/v1/plans", headers={"Authorization": f"Bearer {tok}"}).status_code == 200
            assert c.get(job_url, headers={"Authorization": f"Bearer {tok}"}).status_code == 200
        ro = c.post("/v1/budgets", json={"years": 0.01}, headers={"Authorization": "Bearer read-only-token"})
        assert ro.status_code == 403  # the read token never writes
        spec = c.get("/openapi.json").json()
        assert spec["components"]["securitySchemes"]["bearer"] == {
            "type": "http", "scheme": "bearer", "description": spec["components"]["securitySchemes"]["bearer"][
                "description"]}
        ops = [(path, m, op) for path, item in spec["paths"].items() for m, op in item.items()]
        guarded = {(path, m) for path, m, op in ops if op.get("security") == [{"bearer": []}]}
        assert {(path, m) for path, m, _ in ops if path.startswith("/v1/")} == guarded


# ---------------------------------------------------------------------------------------------------
# service internals: storage recovery, registry rules, numerical faults, in-process use
# ---------------------------------------------------------------------------------------------------
def test_storage_recovery_and_single_server_lock(tmp_path: Path) -> None:
    s = Storage(tmp_path)
    with pytest.raises(StorageError, match="in use"):
        Storage(tmp_path)
    s.insert_job("job_a", "budget", {"request": {}}, "h", None)
    s.insert_job("job_b", "budget", {"request": {}}, "h", None)
    assert s.mark_job_running("job_a")
    s.close()
    s2 = Storage(tmp_path)  # a restart after a crash
    queued = s2.recover()
    a = s2.get_job("job_a")
    assert a is not None and a.status == "interrupted" and a.error and a.error["type"] == "interrupted"
    assert [j.id for j in queued] == ["job_b"]
    assert not s2.update_job_progress("job_a", 0.5, "late")  # a finished job never revives
    assert s2.integrity_check() == "ok"
    s2.close()
    con = sqlite3.connect(tmp_path / "trackkeeper.sqlite3")
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    con.close()


def failing_strategy(req: PlanRequest) -> PlanOutcome:
    raise FloatingPointError("NaN from the density model")


def nan_strategy(req: PlanRequest) -> PlanOutcome:
    sc: Scenario = build_scenario(req, with_profile=False)
    from planner.plan import Maneuver

    m = Maneuver(epoch_s=100.0, delta_a_m=float("nan"), dv1_mps=float("nan"))
    return PlanOutcome(plan=Plan(strategy="kuga", status=PlanStatus.OPTIMAL, horizon_s=sc.horizon_s, maneuvers=(m,)),
                       scenario=sc)


def test_numerical_faults_become_a_status_never_a_nan() -> None:
    req = PlanRequest.model_validate({"horizon_days": 2.0})
    r = run_strategy(failing_strategy, None, req)
    assert r.status == "numerical" and "FloatingPointError" in r.message and r.maneuvers == []
    r = run_strategy(nan_strategy, None, req)
    assert r.status == "numerical"
    assert "NaN" not in json.dumps(r.model_dump(mode="json"))


def test_registry_rules() -> None:
    reg = Registry()
    with pytest.raises(TypeError, match="module-level"):
        reg.register_strategy("nlp", lambda req: failing_strategy(req))
    with pytest.raises(ValueError, match="not one of"):
        reg.register_strategy("simplex", failing_strategy)
    reg.register_strategy("nlp", failing_strategy)
    with pytest.raises(ValueError, match="already registered"):
        reg.register_strategy("nlp", failing_strategy)


def test_plan_local_matches_the_service_contract() -> None:
    p = plan_local(PlanRequest.model_validate({"horizon_days": 3.0}))
    assert p.id.startswith("local_") and p.status in ("degraded", "optimal")
    assert validate_opm(__import__("api.opm", fromlist=["plan_to_opm"]).plan_to_opm(p)) == []
    with pytest.raises(Exception, match="not available in this build"):
        plan_local(PlanRequest.model_validate({"strategy": "constant"}), _registry_without_closed_loop_laws())


def test_local_helpers_for_the_command_line() -> None:
    from pydantic import ValidationError

    from api.schemas import BudgetRequest, error_items
    from api.service import run_job_local

    seen: list[float] = []
    res = run_job_local("budget", BudgetRequest.model_validate({"years": 0.05, "scenario": {"horizon_days": 10.0}}),
                        progress=lambda f, m: seen.append(f))
    assert res["kind"] == "budget" and len(res["periods"]) == 2 and seen[-1] == 1.0
    with pytest.raises(ValidationError) as exc:
        PlanRequest.model_validate({"satellite": _params(mass_kg=-1.0)})
    items = error_items(exc.value.errors(), PlanRequest)
    assert items[0].field == "satellite.mass_kg" and items[0].allowed == "[1, 100000] kg" and items[0].value == -1.0
