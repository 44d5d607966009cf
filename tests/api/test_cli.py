"""The command line: JSON contract of `reference`, `law` and `propagate`, and clean errors."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from api.cli import app

runner = CliRunner()


def _json(args: list[str]) -> dict[str, object]:
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_reference_json_contract() -> None:
    d = _json(["reference", "--N", "14", "--P", "9", "--Q", "26", "--ltdn", "10:30", "--json"])
    assert abs(float(d["semi_major_axis_m"]) - 7148865.0) < 200.0  # INPE
    assert abs(float(d["inclination_deg"]) - 98.504) < 0.01
    assert {"eccentricity_x", "eccentricity_y"} <= d.keys()


def test_kuga_law_example() -> None:
    # Kuga Eqs 11-12 by hand: da0 = sqrt(4/3 a |a_dot| dL / (Omega R)), dt = 2 da0 / |a_dot|; --deadband-m is the
    # half-width as on every command, so +-3900 m is Kuga's full width dL = 7800 m
    d = _json(["law", "kuga", "--decay-rate-m-per-day", "-5.7", "--deadband-m", "3900", "--json"])
    omega_rel = 7.292115e-5 - 2 * math.pi / (365.2421897 * 86400)
    da0 = math.sqrt(4 / 3 * 7148865.0 * (5.7 / 86400) * 7800 / (omega_rel * 6378137.0))
    assert float(d["offset_m"]) == pytest.approx(da0, rel=1e-9)
    assert float(d["interval_days"]) == pytest.approx(2 * da0 / 5.7, rel=1e-9)


def test_two_burn_json() -> None:
    d = _json(["law", "two-burn", "--delta-a-m", "100", "--delta-ex", "1e-5", "--delta-ey", "0", "--json"])
    v = math.sqrt(3.986004418e14 / 7148865.0)
    assert float(d["total_dv_mps"]) == pytest.approx(v * 100 / (2 * 7148865.0), rel=1e-12)
    assert d["degenerate"] is False and {"dv1_mps", "dv2_mps", "u1_deg", "u2_deg"} <= d.keys()


def test_bad_input_is_a_clear_error_not_a_trace() -> None:
    res = runner.invoke(app, ["law", "kuga", "--decay-rate-m-per-day", "5.7", "--deadband-m", "7800"])
    assert res.exit_code == 2 and "decay_rate" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["propagate", "--satellite", "hubble", "--days", "1"])
    assert res.exit_code == 2 and "'hubble' is neither a preset" in res.output


def test_propagate_json_contract() -> None:
    d = _json(["propagate", "--satellite", "cbers", "--profile", "moderate", "--days", "2", "--json"])
    assert {"days", "delta_mean_a_m", "final_drift_m", "max_abs_drift_m", "wall_s"} <= d.keys()
    assert float(d["delta_mean_a_m"]) < 0  # drag lowers a
    assert float(d["final_drift_m"]) > 0  # and drifts the track east (Galski's D grows)


def test_simulate_json_contract(tmp_path: object) -> None:
    import pathlib

    out = pathlib.Path(str(tmp_path)) / "out.json"
    png = pathlib.Path(str(tmp_path)) / "out.png"
    d = _json(["simulate", "--profile", "moderate", "--deadband-m", "3900", "--law", "galski", "--days", "2",
               "--seed", "1", "--json", str(out), "--plot", str(png)])
    keys = {"maneuver_count", "total_delta_a_m", "max_delta_a_m", "min_delta_a_m", "total_dv_mps", "propellant_kg",
            "max_drift_m", "min_drift_m", "time_outside_band_s", "wall_s"}
    assert keys <= d.keys()
    assert d["maneuver_count"] == 0 and d["time_outside_band_s"] == 0.0  # 2 days of drift stay inside +-3.9 km
    assert 0.0 < float(d["max_drift_m"]) < 3900.0
    assert json.loads(out.read_text())["summary"]["maneuver_count"] == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_bad_inputs_fail_before_running() -> None:
    cases = ((["--law", "bang-bang"], "law"), (["--days", "0"], "days"), (["--deadband-m", "-5"], "deadband"),
             (["--profile", "moderate@scale=x"], "scale"), (["--control-margin-m", "2000"], "control_margin_m"))
    for args, field in cases:
        res = runner.invoke(app, ["simulate", *args])
        assert res.exit_code == 2 and field in res.output, res.output


def test_plan_request_errors_are_one_line(tmp_path: object) -> None:
    """Issue 17 front door: a missing request file was a traceback (rc 1); flags beside --request were ignored."""
    res = runner.invoke(app, ["plan", "--request", "/nonexistent/request.json"])
    assert res.exit_code == 2 and "cannot read" in res.output and "Traceback" not in res.output
    from pathlib import Path

    f = Path(str(tmp_path)) / "req.json"
    f.write_text("{}")
    res = runner.invoke(app, ["plan", "--request", str(f), "--days", "90", "--strategy", "nlp"])
    assert res.exit_code == 2 and "--days" in res.output and "--strategy" in res.output


def test_plan_profile_year_sets_the_epoch() -> None:
    """`plan --profile 2016` (refused before) plans on CelesTrak's 2016 from 2016-01-01 (the year's first day)."""
    d = _json(["plan", "--profile", "2016", "--days", "5", "--deadband-m", "1000", "--strategy", "kuga", "--json"])
    assert str(d["initial_state"]["epoch"]).startswith("2016-01-01")  # type: ignore[index]
    sw = d["provenance"]["space_weather"]  # type: ignore[index]
    assert sw["name"].startswith("celestrak") and sw["start"].startswith("2016-01-01")


def test_simulate_year_profile_sets_the_epoch_and_takes_another_years_forecast(tmp_path: object) -> None:
    """Issue 17: `simulate --profile 2016` (failed after 17 s without --epoch) runs from 2016-01-01, and the
    controller's forecast may be another year (`--forecast 2015`, replayed from the same day of year)."""
    from pathlib import Path

    out = Path(str(tmp_path)) / "sim.json"
    res = runner.invoke(app, ["simulate", "--profile", "2016", "--forecast", "2015", "--days", "2", "--law",
                              "galski", "--noise-free", "--json", str(out)])
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    prov = d["summary"]["provenance"]
    assert prov["truth_profile"]["start"].startswith("2016-01-01")
    assert prov["forecast_profile"]["name"].startswith("celestrak 2015 ")
    assert prov["controller_settings"]["ddot_mode"] == "arc"  # the variant that ran is in the JSON


def test_plan_ltdn_band_flag_reaches_the_request() -> None:
    """Issue 21: `--ltdn-band-min` is the request's ltdn_band_min; the plan reports its out-of-plane part."""
    d = _json(["plan", "--strategy", "kuga", "--days", "30", "--ltdn-band-min", "5", "--json"])
    assert d["request"]["ltdn_band_min"] == 5.0  # type: ignore[index]
    assert d["ltdn"]["half_band_min"] == 5.0  # type: ignore[index]


def test_compare_with_a_request_file_keeps_its_own_flags(tmp_path: object, monkeypatch: object) -> None:
    """--request gives compare the satellite and orbit; compare's own --profiles/--days stay allowed, a case flag
    beside the file is refused by name (issue 17: merge or refuse, never ignore)."""
    from pathlib import Path

    import analytics.cli_support as cs

    seen: dict[str, object] = {}

    def fake(profiles: object, bands: object, strategies: object, **kw: object) -> list[dict[str, object]]:
        seen.update(kw, profiles=profiles)
        return []

    monkeypatch.setattr(cs, "run_compare", fake)  # type: ignore[attr-defined]
    f = Path(str(tmp_path)) / "req.json"
    f.write_text(json.dumps({"reference": {"kind": "repeat", "N": 15, "P": 1, "Q": 5}}))
    res = runner.invoke(app, ["compare", "--request", str(f), "--profiles", "2016", "--days", "3"])
    assert res.exit_code == 0, res.output
    assert seen["profiles"] == ["2016"] and seen["reference"].revs_per_day == pytest.approx(15.2)  # type: ignore[attr-defined]
    res = runner.invoke(app, ["compare", "--request", str(f), "--N", "14"])
    assert res.exit_code == 2 and "--N" in res.output and "not allowed with --request" in res.output
