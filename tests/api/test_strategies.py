"""The plan-level strategies of analytics/strategies.py through the HTTP API and the command line.

* ``galski`` / ``constant``: a plan is what the law commands in the closed loop; the maneuvers must be
  those of the same law run directly through analytics (``analytics.scenario.run_scenario``, an
  independent assembly of profile, reference, satellite and controller), burn for burn.
* ``nlp``: the plan carries the planner's D(t) prediction (planner.prediction.PredictionModel), and
  the report draws it with the open-loop truth curve of the verification.
* ``trackkeeper simulate --report`` and ``plan --report`` write the HTML page with the maneuver table.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from analytics.scenario import Scenario, run_scenario
from analytics.strategies import BURN_LEAD_S, GALSKI_DDOT_MODE
from api.cli import app as cli_app
from api.server import create_app
from api.settings import Settings

BAND_M = 1000.0
GALSKI_DAYS = 60.0  # first maneuver after ~5 days at ±1 km on the moderate profile, then one every ~13 days
CONSTANT_DAYS = 30.0  # 3 m steps: a few dozen maneuvers


def _body(strategy: str, days: float, **extra: Any) -> dict[str, Any]:
    return {"horizon_days": days, "strategy": strategy, "deadband": {"min_m": -BAND_M, "max_m": BAND_M},
            "solar_profile": {"kind": "preset", "name": "moderate"}, **extra}


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("strategies"), workers=1, max_horizon_days=400.0))
    with TestClient(app) as c:
        yield c


def _post(client: TestClient, body: dict[str, Any]) -> dict[str, Any]:
    r = client.post("/v1/plans", json=body)
    assert r.status_code == 201, r.text
    out: dict[str, Any] = r.json()
    return out


@pytest.fixture(scope="module")
def galski_plan(client: TestClient) -> dict[str, Any]:
    return _post(client, _body("galski", GALSKI_DAYS))


@pytest.fixture(scope="module")
def nlp_plan(client: TestClient) -> dict[str, Any]:
    return _post(client, _body("nlp", GALSKI_DAYS))


def _table_rows(page: str) -> int:
    m = re.search(r'<table id="maneuvers">.*?<tbody>(.*?)</tbody>', page, re.S)
    assert m, "maneuver table missing"
    return len(re.findall(r"<tr>", m.group(1)))


def _assert_same_burns(plan: dict[str, Any], direct: Any) -> None:
    mans = plan["maneuvers"]
    assert plan["summary"]["maneuver_count"] == len(mans) == direct.summary["maneuver_count"]
    for m, d in zip(mans, direct.maneuvers, strict=True):
        assert m["delta_a_m"] == pytest.approx(d.delta_a_cmd_m, abs=1e-6)
        assert abs(m["dv1_mps"]) == pytest.approx(d.dv_exec_mps, rel=1e-9)
        # the burn sits where the simulator executed it (maneuver epoch BURN_LEAD_S before, u1 at the burn)
        assert m["burns"][0]["center_epoch"] is not None
        assert m["reference_epoch_s"] + BURN_LEAD_S == pytest.approx(d.t_exec_s, abs=1e-3)


def test_galski_plan_is_the_law_run_directly_through_analytics(galski_plan: dict[str, Any]) -> None:
    direct = run_scenario(Scenario(law="galski", profile="moderate", deadband_m=BAND_M, days=GALSKI_DAYS,
                                   navigation=False, ddot_mode=GALSKI_DDOT_MODE))
    assert direct.summary["maneuver_count"] >= 3  # the test means something: several cycles
    p = galski_plan
    assert p["strategy"] == "galski"
    assert p["status"] == ("degraded" if p["verification"]["status"] == "passed" else "unverified")
    _assert_same_burns(p, direct)
    assert all(m["delta_a_m"] > 0.0 for m in p["maneuvers"])  # Galski commands only positive Δa
    # the plan's D(t) is the closed loop's truth D: the same run gives the same extremes
    pred = p["prediction"]
    assert pred is not None and pred["model"].startswith("closed-loop truth simulation")
    assert pred["t_days"][-1] == pytest.approx(GALSKI_DAYS, abs=0.05)
    assert pred["max_drift_m"] == pytest.approx(direct.summary["max_drift_m"], abs=5.0)
    assert pred["min_drift_m"] == pytest.approx(direct.summary["min_drift_m"], abs=5.0)
    law = p["provenance"]["law"]
    assert law["name"] == "galski" and law["parameters"]["d_max_m"] == BAND_M
    assert law["parameters"]["d_min_m"] == -BAND_M and law["parameters"]["ddot_mode"] == GALSKI_DDOT_MODE
    assert "truth" in p["provenance"]["model"]["plant"] and p["provenance"]["model"]["navigation"]
    # the open-loop replay of the extracted burns reproduces the closed loop's truth track
    ver = p["verification"]["summary"]
    assert ver["burns"] == len(p["maneuvers"])
    assert ver["min_drift_m"] == pytest.approx(direct.summary["min_drift_m"], abs=20.0)


def test_constant_plan_is_the_law_run_directly_through_analytics(client: TestClient) -> None:
    p = _post(client, _body("constant", CONSTANT_DAYS))
    direct = run_scenario(Scenario(law="constant", profile="moderate", deadband_m=BAND_M, days=CONSTANT_DAYS,
                                   navigation=False))
    assert direct.summary["maneuver_count"] >= 5
    assert p["strategy"] == "constant"
    _assert_same_burns(p, direct)
    assert all(m["delta_a_m"] == pytest.approx(3.0) for m in p["maneuvers"])  # the law's fixed step
    assert p["provenance"]["law"]["parameters"]["step_m"] == 3.0


def test_galski_plan_with_a_drift_offset_starts_600_m_east(client: TestClient) -> None:
    # starting 600 m east of the reference leaves 600 m less to D_max: the first maneuver comes sooner; the closed
    # loop measures D on the case's track (D(0) = 600 m), so the law's limits are the request's band
    p0 = _post(client, _body("galski", 8.0))
    p1 = _post(client, _body("galski", 8.0, initial_state={"kind": "on_reference", "drift_m": 600.0}))
    assert p1["prediction"]["drift_m"][0] == pytest.approx(600.0, abs=1.0)
    assert p1["maneuvers"] and (not p0["maneuvers"] or p1["maneuvers"][0]["reference_epoch_s"]
                                                < p0["maneuvers"][0]["reference_epoch_s"])
    assert p1["provenance"]["law"]["parameters"]["d_max_m"] == pytest.approx(BAND_M)


def test_closed_loop_laws_start_from_a_cartesian_state(client: TestClient, nlp_plan: dict[str, Any]) -> None:
    # the on-reference state given as an EME2000 vector: the closed loop starts from it, D(0) ~ 0 (Galski Eq 1)
    st = nlp_plan["initial_state"]
    body = _body("galski", 5.0, initial_state={"kind": "cartesian", "epoch": st["epoch"],
                                               "position_m": st["position_m"], "velocity_mps": st["velocity_mps"]})
    r = client.post("/v1/plans", json=body)
    assert r.status_code == 201, r.text
    assert abs(r.json()["prediction"]["drift_m"][0]) < 30.0


def test_report_of_a_galski_plan_has_the_drift_figure_and_every_maneuver(client: TestClient,
                                                                       galski_plan: dict[str, Any]) -> None:
    r = client.get(galski_plan["links"]["report"])
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    page = r.text
    assert re.search(r'<img id="drift-plot"[^>]+src="data:image/png;base64,[A-Za-z0-9+/=]{1000,}"', page)
    assert "closed-loop truth simulation" in page.split('id="drift-caption"')[1].split("</p>")[0]
    assert _table_rows(page) == galski_plan["summary"]["maneuver_count"] >= 1
    opm = client.get(galski_plan["links"]["opm"])  # the OPM works unchanged
    assert opm.status_code == 200 and opm.text.count("MAN_EPOCH_IGNITION") == galski_plan["summary"]["maneuver_count"]


def test_nlp_plan_carries_its_prediction_and_the_report_draws_it(client: TestClient, nlp_plan: dict[str, Any]) -> None:
    p = nlp_plan
    assert p["strategy"] == "nlp" and p["maneuvers"]
    pred = p["prediction"]
    assert pred is not None and pred["model"].startswith("planner prediction model")
    assert pred["drift_m"][0] == pytest.approx(p["initial_state"]["drift_m"], abs=1e-6)
    assert pred["t_days"][0] == 0.0 and pred["t_days"][-1] == pytest.approx(GALSKI_DAYS)
    assert len(pred["t_days"]) > 24 * GALSKI_DAYS * 0.9  # an hourly grid
    # the optimal plan keeps its own model's track in the band (the constraint it was solved under)
    assert pred["inside_band"] is True and -BAND_M - 1.0 <= pred["min_drift_m"] <= pred["max_drift_m"] <= BAND_M + 1.0
    # each burn turns the predicted track: D̈ > 0 between burns, so the local maxima are at the burns
    t, d = pred["t_days"], pred["drift_m"]
    for m in p["maneuvers"]:
        k = min(range(len(t)), key=lambda j: abs(t[j] - m["reference_epoch_s"] / 86400.0))
        assert d[k] >= max(d[max(0, k - 3):k + 4]) - 1e-6
    page = client.get(p["links"]["report"]).text
    caption = page.split('id="drift-caption"')[1].split("</p>")[0]
    assert "planner prediction model" in caption and "open-loop truth" in caption  # both curves drawn
    assert re.search(r'src="data:image/png;base64,', page)
    assert _table_rows(page) == p["summary"]["maneuver_count"]
    series = p["verification"]["summary"]["drift_series"]
    assert len(series["t_days"]) == len(series["drift_m"]) > 100
    assert '"drift_series"' not in page  # the curve is drawn, not dumped into the verification block


# ---------------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------------
runner = CliRunner()


def test_simulate_report_writes_the_page_with_the_maneuver_table(tmp_path: Path) -> None:
    page_path, json_path = tmp_path / "sim.html", tmp_path / "sim.json"
    res = runner.invoke(cli_app, ["simulate", "--law", "galski", "--profile", "moderate", "--deadband-m", "1000",
                                  "--days", "8", "--noise-free", "--ddot-mode", "arc", "--json", str(json_path),
                                  "--report", str(page_path)])
    assert res.exit_code == 0, res.output
    summary = json.loads(json_path.read_text())["summary"]
    assert summary["maneuver_count"] >= 1  # ±1 km is left after ~5 days
    page = page_path.read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and "Closed-loop simulation" in page
    assert re.search(r'<img id="drift-plot"[^>]+src="data:image/png;base64,', page)
    assert _table_rows(page) == summary["maneuver_count"]
    caption = page.split('id="drift-caption"')[1].split("</p>")[0]
    assert "truth D" in caption and "smoothed D" in caption  # noise-free: the controller sees the truth, no estimate
    assert f"{summary['propellant_kg']:.4f} kg" in page  # the fuel figures


def test_plan_report_from_the_command_line(tmp_path: Path) -> None:
    page_path = tmp_path / "plan.html"
    res = runner.invoke(cli_app, ["plan", "--strategy", "kuga", "--days", "20", "--deadband-m", "1000", "--json",
                                  "--report", str(page_path)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    page = page_path.read_text(encoding="utf-8")
    assert _table_rows(page) == out["summary"]["maneuver_count"] >= 1
    assert "predicted D" in page.split('id="drift-caption"')[1]
