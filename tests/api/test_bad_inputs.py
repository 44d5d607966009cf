"""The bad-input catalogue (issue 8): one table of bad requests against ``POST /v1/plans``,
``/v1/budgets`` and ``/v1/comparisons`` (and the command line), each answered 4xx with a message that
names the field, the offending value and the allowed range -- and nothing stored (the plan count of
``GET /v1/plans`` and the rows of every database table unchanged).

JSON (RFC 8259 sec. 6) has no NaN or infinity: they are sent as the non-standard literals ``NaN`` /
``Infinity`` that many encoders emit, as the overflowing number ``1e999`` and as the string ``"NaN"``.
Expected texts (``contains``) are the value as the message quotes it and the allowed range; the field
path is always checked too.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import date, timedelta
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from analytics.registry import default_registry
from api.server import create_app
from api.settings import Settings

TOKEN = "catalogue-token-0123456789"
BODY_LIMIT = 256 * 1024
_D0 = date(2001, 1, 1)


def _days(start: date, n: int, **extra: Any) -> list[dict[str, Any]]:
    return [{"date": (start + timedelta(days=k)).isoformat(), "f107_sfu": 150.0 + 20.0 * math.sin(k / 4.3),
             "ap": 12.0, **extra} for k in range(n)]


def _day(d: str, **kw: Any) -> dict[str, Any]:
    return {"date": d, "f107_sfu": 100.0, **({"ap": 4.0} if not {"ap", "kp", "ap_3h"} & set(kw) else {}), **kw}


def _inline(*days: dict[str, Any]) -> dict[str, Any]:
    return {"kind": "inline", "days": list(days)}


def _params(**kw: Any) -> dict[str, Any]:
    return {"kind": "parameters", "name": "sat", "mass_kg": 1000.0, "drag_area_m2": 10.0, "isp_s": 220.0,
            "thrust_n": 1.0, **kw}


@dataclass(frozen=True)
class Bad:
    """One catalogue entry: where it goes, what is sent, what must come back."""

    name: str
    target: str  # URL path, or "cli"
    body: Any  # dict (sent as JSON), bytes (sent raw), or the CLI's arguments
    field: str | None  # the ErrorItem.field that must be reported (None: no per-field detail, e.g. 401/413)
    contains: tuple[str, ...]  # the value and the allowed range as the message must quote them
    status: int = 422  # exit code 2 for the CLI
    headers: dict[str, str] = dataclasses.field(default_factory=dict)
    app: str = "open"  # "open" or "token" (a server with a bearer token configured)
    setup: Any = None  # (path, body, headers) posted successfully first (idempotency reuse)


P, B, C = "/v1/plans", "/v1/budgets", "/v1/comparisons"
RAW = {"content-type": "application/json"}

CATALOGUE: list[Bad] = [
    # --- NaN and infinity -------------------------------------------------------------------------
    Bad("nan literal horizon", P, b'{"horizon_days": NaN}', "horizon_days", ("nan", "[0.01, 3660] days")),
    Bad("infinity literal horizon", P, b'{"horizon_days": Infinity}', "horizon_days", ("inf", "[0.01, 3660] days")),
    Bad("1e999 horizon", P, b'{"horizon_days": 1e999}', "horizon_days", ("inf", "[0.01, 3660] days")),
    Bad("NaN as a string", P, {"horizon_days": "NaN"}, "horizon_days", ('"NaN"', "[0.01, 3660] days")),
    Bad("-infinity drift", P, b'{"initial_state": {"kind": "on_reference", "drift_m": -Infinity}}',
        "initial_state.drift_m", ("-inf", "[-100000, 100000] m")),
    Bad("nan preset mass", P, b'{"satellite": {"kind": "preset", "name": "cbers", "mass_kg": NaN}}',
        "satellite.mass_kg", ("nan", "[1, 100000] kg")),
    Bad("nan f107 in a profile", P, b'{"horizon_days": 1.0, "solar_profile": {"kind": "inline", "days": ['
        b'{"date": "2001-01-01", "f107_sfu": NaN, "ap": 4.0}, {"date": "2001-01-02", "f107_sfu": 100.0, "ap": 4.0}]}}',
        "solar_profile.days[0].f107_sfu", ("nan", "[50, 400] sfu")),
    Bad("infinite budget years", B, b'{"years": 1e999}', "years", ("inf", "(0, 30] years")),
    # --- satellite ----------------------------------------------------------------------------------
    Bad("negative mass", P, {"satellite": _params(mass_kg=-5.0)}, "satellite.mass_kg", ("-5.0", "[1, 100000] kg")),
    Bad("zero mass", P, {"satellite": _params(mass_kg=0.0)}, "satellite.mass_kg", ("0.0", "[1, 100000] kg")),
    Bad("zero area", P, {"satellite": _params(drag_area_m2=0.0)}, "satellite.drag_area_m2",
        ("0.0", "[0.001, 1000] m^2")),
    Bad("negative area", P, {"satellite": _params(drag_area_m2=-2.0)}, "satellite.drag_area_m2",
        ("-2.0", "[0.001, 1000] m^2")),
    Bad("negative isp", P, {"satellite": _params(isp_s=-1.0)}, "satellite.isp_s", ("-1.0", "[10, 10000] s")),
    # the fuzz's reentry case: a = 6528137 m, e = 0.0625 (perigee 258 km under the surface)
    Bad("reference perigee under the floor", P, {"reference": {"kind": "mean_elements", "semi_major_axis_m": 6528137.0,
                                                              "inclination_deg": 1.0, "eccentricity_x": 0.0625}},
        "reference", ("6120128", "a(1 - e) >= 6528137 m")),
    # 1e-4 N on 48 t: a 0.1 m/s burn lasts 1.5 years of thrusting (a plan like it ran past the 503 timeout, session 3)
    Bad("thrust too low for the mass", P, {"satellite": _params(mass_kg=48000.0, thrust_n=1e-4)},
        "satellite.thrust_n", ("0.0001", "[0.048, 1e4] N")),
    Bad("mass as a boolean", P, {"satellite": _params(mass_kg=True)}, "satellite.mass_kg", ("true", "[1, 100000] kg")),
    Bad("unknown satellite", P, {"satellite": {"kind": "preset", "name": "landsat"}}, "satellite.name",
        ('"landsat"', '["cbers"]')),
    Bad("unknown satellite kind", P, {"satellite": {"kind": "tle"}}, "satellite", ("tle", '"preset", "parameters"')),
    # --- space weather ------------------------------------------------------------------------------
    Bad("f107 below 50", P, {"horizon_days": 2.0, "solar_profile": _inline(
        _day("2001-01-01", f107_sfu=40.0), *_days(date(2001, 1, 2), 3))}, "solar_profile.days[0].f107_sfu",
        ("40.0", "[50, 400] sfu")),
    Bad("f107 above 400", P, {"horizon_days": 2.0, "solar_profile": _inline(
        *_days(_D0, 1), _day("2001-01-02", f107_sfu=401.0), *_days(date(2001, 1, 3), 2))},
        "solar_profile.days[1].f107_sfu", ("401.0", "[50, 400] sfu")),
    Bad("ap above 400", P, {"horizon_days": 1.0, "solar_profile": _inline(
        _day("2001-01-01", ap=401.0), _day("2001-01-02"))}, "solar_profile.days[0].ap", ("401.0", "[0, 400]")),
    Bad("negative ap", P, {"horizon_days": 1.0, "solar_profile": _inline(
        _day("2001-01-01"), _day("2001-01-02", ap=-1.0))}, "solar_profile.days[1].ap", ("-1.0", "[0, 400]")),
    Bad("kp above 9", P, {"horizon_days": 1.0, "solar_profile": _inline(
        _day("2001-01-01", kp=9.5), _day("2001-01-02", kp=1.0))}, "solar_profile.days[0].kp", ("9.5", "[0, 9]")),
    Bad("negative kp", P, {"horizon_days": 1.0, "solar_profile": _inline(
        _day("2001-01-01", kp=-0.5), _day("2001-01-02", kp=1.0))}, "solar_profile.days[0].kp", ("-0.5", "[0, 9]")),
    Bad("ap_3h of two values", P, {"horizon_days": 1.0, "solar_profile": _inline(_day("2001-01-01", ap_3h=[1.0, 2.0]))},
        "solar_profile.days[0].ap_3h", ("[1.0, 2.0]", "8 to 8 items")),
    Bad("no geomagnetic index", P, {"horizon_days": 1.0, "solar_profile": _inline(
        {"date": "2001-01-01", "f107_sfu": 100.0})}, "solar_profile.days[0].ap_3h", ("none", "one of ap [0, 400]")),
    Bad("duplicate dates", P, {"horizon_days": 1.0, "solar_profile": _inline(_day("2001-01-01"), _day("2001-01-01"))},
        "solar_profile.days", ("days[1].date = 2001-01-01 is duplicated", "allowed: 2001-01-02")),
    Bad("unordered dates", P, {"horizon_days": 1.0, "solar_profile": _inline(_day("2001-01-02"), _day("2001-01-01"))},
        "solar_profile.days", ("days[1].date = 2001-01-01 comes before", "allowed: 2001-01-03")),
    Bad("gap in the profile", P, {"horizon_days": 1.0, "solar_profile": _inline(
        _day("2001-01-01"), _day("2001-01-04"))}, "solar_profile.days",
        ("days[1].date = 2001-01-04 leaves a gap", "allowed: 2001-01-02")),
    Bad("profile shorter than the horizon", P, {"horizon_days": 30.0, "solar_profile": {
        "kind": "inline", "days": _days(_D0, 10)}}, "solar_profile",
        ("covers 2001-01-01..2001-01-10", "covering 2001-01-01..2001-01-31")),
    Bad("celestrak end before start", P, {"solar_profile": {"kind": "celestrak", "start": "2003-01-01",
                                                             "end": "2002-01-01"}},
        "solar_profile.end", ("2002-01-01", ">= 2003-01-01")),
    Bad("celestrak range misses the horizon", P, {"horizon_days": 30.0, "solar_profile": {
        "kind": "celestrak", "start": "2001-01-01", "end": "2001-01-10"}}, "solar_profile",
        ("2001-01-01..2001-01-10", "covering 2001-01-01..2001-01-31")),
    Bad("celestrak before the records", P, {"solar_profile": {"kind": "celestrak", "start": "1900-01-01",
                                                               "end": "1901-01-01"}},
        "solar_profile.start", ("1900-01-01", "[1957-10-01, 2041-10-01]")),  # the CelesTrak data's coverage
    Bad("unknown preset profile", P, {"solar_profile": {"kind": "preset", "name": "stormy"}}, "solar_profile.name",
        ('"stormy"', '"moderate", "critical"')),
    # --- horizon ------------------------------------------------------------------------------------
    Bad("horizon zero", P, {"horizon_days": 0.0}, "horizon_days", ("0.0", "[0.01, 3660] days")),
    Bad("horizon negative", P, {"horizon_days": -3.0}, "horizon_days", ("-3.0", "[0.01, 3660] days")),
    Bad("horizon beyond the schema limit", P, {"horizon_days": 4000.0}, "horizon_days",
        ("4000.0", "[0.01, 3660] days")),
    Bad("horizon beyond the server limit", P, {"horizon_days": 500.0}, "horizon_days", ("500", "(0, 400] days")),
    Bad("horizon as a string", P, {"horizon_days": "60"}, "horizon_days", ('"60"', "[0.01, 3660] days")),
    # --- dead-band ----------------------------------------------------------------------------------
    Bad("inverted dead-band", P, {"deadband": {"min_m": 5000.0, "max_m": -5000.0}}, "deadband.max_m",
        ("-5000.0", "[5010, 100000] m")),
    Bad("zero dead-band", P, {"deadband": {"min_m": 100.0, "max_m": 100.0}}, "deadband.max_m",
        ("100.0", "[110, 100000] m")),
    Bad("dead-band min above the default max", P, {"deadband": {"min_m": 6000.0}}, "deadband.max_m",
        ("3900.0", "[6010, 100000] m")),
    Bad("drift outside the band", P, {"initial_state": {"kind": "on_reference", "drift_m": 7000.0}}, "deadband",
        ("7000.0", "[-3900, 3900] m")),
    Bad("dead-band beyond 100 km", P, {"deadband": {"min_m": -2e5, "max_m": 5000.0}}, "deadband.min_m",
        ("-200000.0", "[-100000, 100000] m")),
    # --- options, fuel, reference, state -------------------------------------------------------------
    Bad("eccentricity tolerance zero", P, {"eccentricity_tolerance": 0.0}, "eccentricity_tolerance",
        ("0.0", "(0, 0.01]")),
    Bad("xi of one", P, {"kuga": {"decay_rate_uncertainty": 1.0}}, "kuga.decay_rate_uncertainty", ("1.0", "[0, 0.9]")),
    Bad("fuel budget above the mass", P, {"fuel_budget_kg": 2000.0}, "fuel_budget_kg", ("2000.0", "[0, 1450] kg")),
    Bad("negative fuel budget", P, {"fuel_budget_kg": -1.0}, "fuel_budget_kg", ("-1.0", "(0, 100000] kg")),
    Bad("P/Q not coprime", P, {"reference": {"kind": "repeat", "N": 14, "P": 13, "Q": 26}}, "reference.P",
        ("13/26", "P coprime with Q")),
    Bad("P not below Q", P, {"reference": {"kind": "repeat", "N": 14, "P": 30, "Q": 26}}, "reference.P",
        ("P = 30", "[0, 25]")),
    Bad("Q below the default P", P, {"reference": {"kind": "repeat", "Q": 5}}, "reference.P", ("P = 9", "[0, 4]")),
    Bad("N not an integer", P, {"reference": {"kind": "repeat", "N": 14.5}}, "reference.N", ("14.5", "[10, 17]")),
    Bad("bad local time", P, {"reference": {"kind": "repeat", "ltdn": "25:00"}}, "reference.ltdn",
        ('"25:00"', "[01][0-9]|2[0-3]")),
    Bad("equatorial explicit reference", P, {"reference": {"kind": "mean_elements", "semi_major_axis_m": 7.1e6,
                                                           "inclination_deg": 0.5}},
        "reference.inclination_deg", ("0.5", "[1, 179] deg")),
    Bad("explicit reference below LEO", P, {"reference": {"kind": "mean_elements", "semi_major_axis_m": 6.5e6,
                                                          "inclination_deg": 98.0}},
        "reference.semi_major_axis_m", ("6500000.0", "[6528137, 8378137] m")),
    Bad("naive epoch", P, {"initial_state": {"kind": "on_reference", "epoch": "2001-01-01T00:00:00"}},
        "initial_state.epoch", ('"2001-01-01T00:00:00"', "with a UTC offset")),
    Bad("epoch before 1958", P, {"initial_state": {"kind": "on_reference", "epoch": "1900-01-01T00:00:00Z"}},
        "initial_state.epoch", ("1900-01-01T00:00:00", "allowed range [1958-01-01")),
    Bad("cartesian state below LEO", P, {"initial_state": {
        "kind": "cartesian", "epoch": "2001-01-01T00:00:00Z", "position_m": [6.0e6, 0.0, 0.0],
        "velocity_mps": [0.0, 7.5e3, 0.0]}}, "initial_state.position_m", ("6000000.0", "[6428137, 8478137] m")),
    Bad("cartesian state not a LEO orbit", P, {"initial_state": {
        "kind": "cartesian", "epoch": "2001-01-01T00:00:00Z", "position_m": [1.354e6, 7.025e6, -1.4e4],
        "velocity_mps": [1084.0, -201.7, -1.0]}}, "initial_state.velocity_mps", ("1084.0", "e < 0.1")),
    Bad("node off the local time (model check)", P, {"horizon_days": 5.0, "initial_state": {
        "kind": "elements", "epoch": "2001-01-01T00:00:00Z", "semi_major_axis_m": 7155e3, "eccentricity": 1e-3,
        "inclination_deg": 98.5, "raan_deg": 200.0, "arg_of_perigee_deg": 90.0, "mean_anomaly_deg": 0.0}},
        "initial_state.raan", ("the mean node 200.", "allowed range ±1 deg")),
    # --- unknown fields, wrong types, strategies ----------------------------------------------------------
    Bad("unknown top-level field", P, {"horizon": 30}, "horizon", ("30", "known fields: satellite")),
    Bad("unknown nested field", P, {"deadband": {"min_m": -5000.0, "max_m": 5000.0, "width_m": 3.0}},
        "deadband.width_m", ("3.0", "known fields: min_m, max_m")),
    Bad("unknown strategy", P, {"strategy": "magic"}, "strategy", ('"magic"', '"nlp", "milp", "kuga"')),
    Bad("strategy not in this build", P, {"strategy": "constant"}, "strategy", ("constant", '"kuga"')),
    Bad("deadband as a number", P, {"deadband": 5000}, "deadband", ("5000", "a JSON object")),
    # --- the body itself ----------------------------------------------------------------------------
    Bad("not JSON", P, b'{"horizon_days": 3', "body", ("at character 18", "a JSON document")),
    Bad("body not an object", P, b"[1, 2, 3]", "body", ("[1, 2, 3]", "a JSON object")),
    Bad("body not UTF-8", P, b'{"horizon_days": "\xff\xfe"}', "body", ("cannot be decoded", "UTF-8")),
    Bad("oversized body", P, json.dumps({"horizon_days": 1.0, "pad": "x" * (300 * 1024)}).encode(), None,
        (f"{len(json.dumps({'horizon_days': 1.0, 'pad': 'x' * (300 * 1024)}))} bytes",
         f"limit of {BODY_LIMIT} bytes"), status=413),
    Bad("oversized budget body", B, json.dumps({"years": 1.0, "pad": "y" * BODY_LIMIT}).encode(), None,
        (f"limit of {BODY_LIMIT} bytes",), status=413),
    # --- idempotency keys ---------------------------------------------------------------------------
    Bad("idempotency key reused with another plan", P, {"horizon_days": 3.0}, "Idempotency-Key",
        ("reuse-plan-1", "a new key for a different body"), headers={"Idempotency-Key": "reuse-plan-1"},
        setup=(P, {"horizon_days": 2.0}, {"Idempotency-Key": "reuse-plan-1"})),
    Bad("idempotency key reused with another budget", B, {"years": 0.02, "scenario": {"horizon_days": 3.0}},
        "Idempotency-Key", ("reuse-budget-1", "a new key for a different body"),
        headers={"Idempotency-Key": "reuse-budget-1"},
        setup=(B, {"years": 0.01, "scenario": {"horizon_days": 3.0}}, {"Idempotency-Key": "reuse-budget-1"})),
    Bad("idempotency key too long", P, {"horizon_days": 2.0}, "Idempotency-Key",
        ("x" * 40, "at most 255 characters"), headers={"Idempotency-Key": "x" * 300}),
    Bad("idempotency key with a space", C, {"scenario": {"horizon_days": 2.0}}, "Idempotency-Key",
        ('"two words"', r"text matching ^[\x21-\x7e]+$"), headers={"Idempotency-Key": "two words"}),
    # --- budgets ------------------------------------------------------------------------------------
    Bad("budget of zero years", B, {"years": 0.0}, "years", ("0.0", "(0, 30] years")),
    Bad("budget of negative years", B, {"years": -1.0}, "years", ("-1.0", "(0, 30] years")),
    Bad("budget beyond the schema limit", B, {"years": 31.0}, "years", ("31.0", "(0, 30] years")),
    Bad("budget beyond the server limit", B, {"years": 5.0, "scenario": {"horizon_days": 30.0}}, "years",
        ("years = 5", "(0, 3] years")),
    Bad("budget years as a string", B, {"years": "1"}, "years", ('"1"', "(0, 30] years")),
    Bad("budget with too many periods", B, {"years": 3.0, "scenario": {"horizon_days": 0.5}},
        "scenario.horizon_days", ("2192 planning periods", ">= 1.10 days")),
    Bad("budget scenario beyond the server horizon", B, {"years": 1.0, "scenario": {"horizon_days": 500.0}},
        "scenario.horizon_days", ("500", "(0, 400] days")),
    Bad("budget profile not covering the years", B, {"years": 1.0, "scenario": {
        "horizon_days": 30.0, "solar_profile": {"kind": "inline", "days": _days(_D0, 40)}}}, "years",
        ("covers 2001-01-01..2001-02-09", "covering 2001-01-01..2002-01-01")),
    Bad("budget strategy not in this build", B, {"years": 1.0, "scenario": {"horizon_days": 30.0,
                                                                            "strategy": "constant"}},
        "scenario.strategy", ("constant", '"kuga"')),
    Bad("budget with negative mass", B, {"years": 1.0, "scenario": {"satellite": _params(mass_kg=-1.0)}},
        "scenario.satellite.mass_kg", ("-1.0", "[1, 100000] kg")),
    Bad("budget Monte Carlo samples beyond the schema limit", B, {"years": 1.0, "samples": 20000}, "samples",
        ("20000", "10000")),
    Bad("budget Monte Carlo samples beyond the server limit", B, {"years": 1.0, "samples": 5000}, "samples",
        ("samples = 5000", "[0, 2000]")),
    Bad("budget Monte Carlo of an unknown strategy", B, {"years": 1.0, "samples": 10, "strategy": "bang-bang"},
        "strategy", ("bang-bang", "nlp-mpc")),
    Bad("budget Monte Carlo with a negative drag spread", B,
        {"years": 1.0, "samples": 10, "uncertainty": {"drag_area_cd_sigma_pct": -1.0}},
        "uncertainty.drag_area_cd_sigma_pct", ("-1.0", "[0, 30] %")),
    # --- comparisons --------------------------------------------------------------------------------
    Bad("comparison of no strategies", C, {"strategies": []}, "strategies", ("[]", "1 to 5 items")),
    Bad("comparison of six strategies", C, {"strategies": ["kuga", "nlp", "milp", "galski", "constant", "kuga"]},
        "strategies", ('"constant"', "1 to 5 items")),
    Bad("comparison listing a strategy twice", C, {"strategies": ["kuga", "kuga"]}, "strategies",
        ('["kuga", "kuga"]', "distinct names")),
    Bad("comparison of an unknown strategy", C, {"strategies": ["magic"]}, "strategies[0]",
        ('"magic"', '"nlp", "milp"')),
    Bad("comparison of a strategy not in this build", C, {"strategies": ["kuga", "constant"]}, "strategies.1",
        ("constant", '"kuga"')),
    Bad("comparison scenario with an inverted band", C, {"scenario": {"deadband": {"min_m": 10.0, "max_m": 0.0}}},
        "scenario.deadband.max_m", ("0.0", "[20, 100000] m")),
    Bad("comparison scenario beyond the server horizon", C, {"scenario": {"horizon_days": 1000.0}},
        "scenario.horizon_days", ("1000", "(0, 400] days")),
    # --- bearer token (a server with TRACKKEEPER_TOKEN set) --------------------------------------------
    Bad("plan without the token", P, {"horizon_days": 2.0}, None, ("Authorization: Bearer <token>",), status=401,
        app="token"),
    Bad("plan with a wrong token", P, {"horizon_days": 2.0}, None, ("not valid",), status=403,
        headers={"Authorization": "Bearer wrong"}, app="token"),
    Bad("plan with a Basic credential", P, {"horizon_days": 2.0}, None, ("not valid",), status=403,
        headers={"Authorization": f"Basic {TOKEN}"}, app="token"),
    Bad("bad plan without the token (auth first)", P, {"horizon_days": -1.0}, None,
        ("Authorization: Bearer <token>",), status=401, app="token"),
    Bad("budget without the token", B, {"years": 0.01}, None, ("Authorization: Bearer <token>",), status=401,
        app="token"),
    Bad("comparison without the token", C, {"scenario": {"horizon_days": 2.0}}, None,
        ("Authorization: Bearer <token>",), status=401, app="token"),
    # --- the command line (exit code 2, one line per error, no trace) ----------------------------------
    Bad("cli plan of zero days", "cli", ["plan", "--days", "0"], "horizon_days", ("0.0", "[0.01, 3660] days"),
        status=2),
    Bad("cli plan of nan days", "cli", ["plan", "--days", "nan"], "horizon_days", ("nan", "[0.01, 3660] days"),
        status=2),
    Bad("cli plan with a negative dead-band", "cli", ["plan", "--deadband-m", "-5"], "deadband.max_m",
        ("-5.0", "[15, 100000] m"), status=2),
    Bad("cli plan with a negative fuel budget", "cli", ["plan", "--fuel-budget-kg", "-1"], "fuel_budget_kg",
        ("-1.0", "(0, 100000] kg"), status=2),
    Bad("cli plan on an unknown profile", "cli", ["plan", "--profile", "stormy"], "profile",
        ("'stormy'", "moderate"), status=2),
    Bad("cli budget of too many Monte Carlo samples", "cli", ["budget", "--samples", "20000"], "samples",
        ("20000", "1..10000"), status=2),
    Bad("cli budget of zero years", "cli", ["budget", "--years", "0"], "years", ("0.0", "(0, "), status=2),
]


# --------------------------------------------------------------------------------------------------
# servers and the "nothing stored" probe
# --------------------------------------------------------------------------------------------------
@dataclass
class Served:
    client: TestClient
    data_dir: Path


def _registry() -> Any:
    reg = default_registry()
    reg.strategies.pop("constant", None)  # one strategy this server does not offer, whatever the build has
    return reg


@pytest.fixture(scope="module")
def servers(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Served]]:
    out: dict[str, Served] = {}
    clients = []
    for name, token in (("open", None), ("token", TOKEN)):
        d = tmp_path_factory.mktemp(f"bad-{name}")
        cfg = Settings(data_dir=d, workers=1, max_horizon_days=400.0, max_budget_years=3, body_limit_bytes=BODY_LIMIT,
                       token=token)  # type: ignore[arg-type]
        c = TestClient(create_app(cfg, _registry()))
        c.__enter__()
        clients.append(c)
        out[name] = Served(c, d)
    try:
        yield out
    finally:
        for c in clients:
            c.__exit__(None, None, None)


def _rows(data_dir: Path) -> dict[str, int]:
    """Row counts of every table, read through a separate read-only connection (WAL: committed data)."""
    con = sqlite3.connect(f"file:{data_dir / 'trackkeeper.sqlite3'}?mode=ro", uri=True)
    try:
        tables = [r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        return {t: int(con.execute(f'SELECT COUNT(*) FROM "{t}"').fetchone()[0]) for t in tables}
    finally:
        con.close()


def _post(c: TestClient, url: str, body: Any, headers: dict[str, str]) -> Any:
    if isinstance(body, bytes):
        return c.post(url, content=body, headers={**RAW, **headers})
    return c.post(url, json=body, headers=headers)


# --------------------------------------------------------------------------------------------------
# the test
# --------------------------------------------------------------------------------------------------
def test_catalogue_is_big_enough_and_names_unique() -> None:
    names = [b.name for b in CATALOGUE]
    assert len(set(names)) == len(names)
    http = [b for b in CATALOGUE if b.target != "cli"]
    assert len(http) >= 40 and {P, B, C} <= {b.target for b in http}


@pytest.mark.parametrize("bad", CATALOGUE, ids=[b.name for b in CATALOGUE])
def test_bad_input_is_rejected_naming_field_value_and_range(servers: dict[str, Served], bad: Bad) -> None:
    if bad.target == "cli":
        _check_cli(bad)
        return
    srv = servers[bad.app]
    c = srv.client
    if bad.setup is not None:
        url, body, headers = bad.setup
        first = c.post(url, json=body, headers=headers)
        assert first.status_code in (201, 202), first.text
    reads = {"Authorization": f"Bearer {TOKEN}"} if bad.app == "token" else {}  # reads need it too (issue 19)
    plans_before = c.get("/v1/plans?limit=1", headers=reads).json()["total"]
    rows_before = _rows(srv.data_dir)

    r = _post(c, bad.target, bad.body, bad.headers)

    assert r.status_code == bad.status, (bad.name, r.status_code, r.text[:500])
    err = r.json()
    assert set(err) == {"error", "message", "detail"}, err  # an ErrorResponse, never a trace
    if bad.field is None:
        text = err["message"]
    else:
        assert err["error"] == "validation_error" and err["detail"], err
        fields = [d["field"] for d in err["detail"]]
        assert bad.field in fields, (bad.name, fields)
        item = err["detail"][fields.index(bad.field)]
        text = item["message"]
        assert bad.field in text, (bad.name, text)  # the field path, in the message itself
        # structured too (model-level InputErrors from the worker carry the range in the text only)
        assert item["allowed"] is not None or (item["type"] == "input_error" and "allowed" in text), (bad.name, item)
        assert err["message"] == err["detail"][0]["message"]
        if bad.contains[0] in ("nan", "inf", "-inf"):  # echoed as a string (the response is strict JSON)
            assert item["value"] == bad.contains[0] and item["type"] == "finite_number", item
    for want in bad.contains:  # the value as given and the allowed range
        assert want in text, (bad.name, want, text)
    assert c.get("/v1/plans?limit=1", headers=reads).json()["total"] == plans_before  # nothing stored ...
    assert _rows(srv.data_dir) == rows_before  # ... in any table (plans, jobs, idempotency keys)


def _check_cli(bad: Bad) -> None:
    from api.cli import app

    res = CliRunner().invoke(app, bad.body)
    out = res.output
    assert res.exit_code == bad.status, (bad.name, res.exit_code, out[-2000:])
    assert "Traceback" not in out
    lines = [ln for ln in out.splitlines() if ln.startswith("error:")]
    assert lines, out
    line = next((ln for ln in lines if bad.field is not None and bad.field in ln), lines[0])
    assert bad.field is None or bad.field in line, (bad.name, lines)
    for want in bad.contains:
        assert want in line, (bad.name, want, line)
