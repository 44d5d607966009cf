"""Issue 17: a phased SSO that is not CBERS runs plan, simulate and compare from the command line with
no code change. The case: 15 + 1/5 revolutions per nodal day (~500 km), descending node 13:30, 800 kg,
5 m^2, Isp 220 s, 1 N thrusters, on the real 2016 CelesTrak year (the epoch follows the year).

Outside references: the free truth propagation of the same case (no burns) leaves the ±1 km band within
the run, so the burns were needed; the burns' total Δa matches the natural decay of mean a over the
horizon (what drag removes must be put back, to within what the band lets the state keep); the
plan's propellant is not below the cvxpy lower bound; the reference follows models.reference's design
for N, P, Q (Kuga 1996 Eq 2 with J2 secular rates) - not the CBERS orbit.
"""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from api.cli import app
from models.reference import design_reference

CASE = ["--N", "15", "--P", "1", "--Q", "5", "--ltdn", "13:30", "--mass-kg", "800", "--area-m2", "5",
        "--isp-s", "220", "--thrust-n", "1", "--profile", "2016", "--deadband-m", "1000"]
runner = CliRunner()


def _run(args: list[str]) -> dict:
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    return json.loads(res.output)


@pytest.fixture(scope="module")
def free_20d() -> dict:
    return _run(["propagate", *CASE[:-2], "--days", "20", "--json"])


def test_free_truth_leaves_the_band_and_the_reference_is_the_users(free_20d: dict) -> None:
    ref = design_reference(15, 1, 5, 13.5)
    assert free_20d["reference"]["semi_major_axis_m"] == pytest.approx(ref.a_m, abs=1e-3)
    assert abs(free_20d["reference"]["semi_major_axis_m"] - 7148865.0) > 2e5  # not the CBERS orbit
    assert free_20d["epoch"].startswith("2016-01-01")
    assert free_20d["max_abs_drift_m"] > 1000.0  # without burns the ±1 km band is lost within 20 days


def test_closed_loop_nlp_mpc_holds_the_band_on_a_non_cbers_case(free_20d: dict) -> None:
    s = _run(["simulate", *CASE, "--law", "nlp-mpc", "--days", "20"])
    assert s["time_outside_band_s"] == 0.0
    assert s["maneuver_count"] >= 1
    # what the burns put back is what drag took (the free run's decay), within the band's allowance
    assert s["total_delta_a_m"] == pytest.approx(-free_20d["delta_mean_a_m"], rel=0.35)
    assert s["final_mass_kg"] < 800.0


def test_plan_on_a_non_cbers_case_is_verified_and_above_the_fuel_bound() -> None:
    out = _run(["plan", *CASE, "--days", "30", "--strategy", "nlp", "--json"])
    assert out["status"] == "optimal" and out["verification"]["status"] == "passed", out["verification"]
    summary = out["summary"]
    assert summary["propellant_kg"] >= summary["propellant_lower_bound_kg"] * (1 - 1e-6)
    assert out["request"]["reference"]["N"] == 15 and out["request"]["satellite"]["mass_kg"] == 800.0


def test_request_file_and_flags_are_not_mixed(tmp_path) -> None:
    req = tmp_path / "req.json"
    req.write_text(json.dumps({"reference": {"kind": "repeat", "N": 15, "P": 1, "Q": 5}}))
    res = runner.invoke(app, ["simulate", "--request", str(req), "--N", "14", "--days", "2"])
    assert res.exit_code == 2 and "--n-revs" not in res.output and "not allowed with --request" in res.output


def test_budget_on_a_non_cbers_case_puts_back_what_drag_takes() -> None:
    # the fast model's nominal run over 36 days against the free truth's decay of mean a over the same days
    free = _run(["propagate", *CASE[:-2], "--days", "36.5", "--json"])
    out = _run(["budget", *[a for a in CASE if a not in ("--profile", "2016")], "--profile", "2016", "--start",
                "2016-01-01", "--years", "0.1", "--samples", "4", "--strategy", "nlp", "--json"])
    assert out["settings"]["reference"]["revs_per_day"] == pytest.approx(15.2)
    assert out["settings"]["satellite"]["mass_kg"] == 800.0
    assert out["nominal"]["total_delta_a_m"] == pytest.approx(-free["delta_mean_a_m"], rel=0.35)
