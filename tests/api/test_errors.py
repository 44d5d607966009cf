"""How a bad request is told (issue 17): a misspelt field comes first, with the name it was probably meant to be,
ahead of the checks it may have caused (a horizon left at its 365-day default no longer covered by the profile);
a large input is described, never echoed back whole; a body sent without ``Content-Type: application/json`` is
415 Unsupported Media Type (RFC 9110 sec. 15.5.16) naming the header, not a puzzling "valid dictionary" 422.

The request used is the README's own example (docs/examples/plan_request.json: a 64-day inline profile, 60-day
horizon), as a new user would edit it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from api.schemas import ECHO_MAX_CHARS, PlanRequest, echo_value, error_items
from api.server import create_app
from api.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE: dict[str, Any] = json.loads((ROOT / "docs/examples/plan_request.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    # no lifespan (no ``with``): every request here is refused before it reaches the service
    return TestClient(create_app(Settings(data_dir=tmp_path_factory.mktemp("errors"), workers=1)))


def _misspelt(key: str, wrong: str) -> dict[str, Any]:
    body = dict(EXAMPLE)
    body[wrong] = body.pop(key)
    return body


def test_misspelt_field_comes_first_with_the_meant_name(client: TestClient) -> None:
    r = client.post("/v1/plans", json=_misspelt("horizon_days", "horizon_dayz"))
    assert r.status_code == 422
    err = r.json()
    first = err["detail"][0]
    assert first["field"] == "horizon_dayz" and first["type"] == "extra_forbidden"
    assert "did you mean horizon_days?" in first["message"] and err["message"] == first["message"]
    # the consequence (the horizon defaulted to 365 days, past the 64-day profile) is still told, after it
    types = [d["type"] for d in err["detail"]]
    assert types == ["extra_forbidden", "profile_coverage"], types
    coverage = err["detail"][1]
    assert coverage["value"] == "2001-01-01..2001-03-05"  # the span it covers, not the profile sent


def test_nested_misspelt_field(client: TestClient) -> None:
    body = dict(EXAMPLE, deadband={"min_m": -3900, "max_mm": 3900})
    first = client.post("/v1/plans", json=body).json()["detail"][0]
    assert first["field"] == "deadband.max_mm" and "did you mean max_m?" in first["message"]


def test_unknown_field_without_a_close_name_has_no_guess(client: TestClient) -> None:
    first = client.post("/v1/plans", json=dict(EXAMPLE, colour="blue")).json()["detail"][0]
    assert first["field"] == "colour" and "did you mean" not in first["message"]
    assert "known fields:" in first["message"] and "horizon_days" in first["message"]


def test_large_inputs_are_not_echoed(client: TestClient) -> None:
    sent = json.dumps(EXAMPLE["solar_profile"])
    bad = dict(EXAMPLE, solar_profile=dict(EXAMPLE["solar_profile"], kind="inlin"))  # a wrong tag
    r = client.post("/v1/plans", json=bad)
    assert r.status_code == 422
    for item in r.json()["detail"]:
        assert len(json.dumps(item["value"])) <= ECHO_MAX_CHARS + 2, item
    assert len(r.content) < len(sent) / 2, len(r.content)  # the answer is not the request sent back


def test_echo_value_describes_what_it_does_not_echo() -> None:
    assert echo_value(3.5) == 3.5 and echo_value({"a": 1}) == {"a": 1}
    profile = EXAMPLE["solar_profile"]
    assert echo_value(profile) == f"an object with {len(profile)} fields ({', '.join(profile)}); not echoed"
    assert echo_value(list(range(500))) == "an array of 500 items; not echoed"
    assert echo_value(b"x" * 4000) == "4000 bytes; not echoed"


def test_same_order_for_the_command_line() -> None:
    # api.cli turns the same pydantic errors into its one-line messages through error_items
    with pytest.raises(ValidationError) as caught:
        PlanRequest.model_validate(_misspelt("horizon_days", "horizon_dayz"))
    items = error_items(caught.value.errors(), PlanRequest)
    assert [i.type for i in items] == ["extra_forbidden", "profile_coverage"]
    assert items[0].message.startswith("horizon_dayz = 60: unknown field (did you mean horizon_days?)")


@pytest.mark.parametrize("ctype", [None, "text/plain", "application/x-www-form-urlencoded"])
def test_body_not_sent_as_json_is_415_naming_content_type(client: TestClient, ctype: str | None) -> None:
    headers = {} if ctype is None else {"content-type": ctype}
    for path in ("/v1/plans", "/v1/budgets", "/v1/comparisons"):
        r = client.post(path, content=json.dumps(EXAMPLE).encode(), headers=headers)
        assert r.status_code == 415, (path, ctype, r.text[:300])
        err = r.json()
        assert err["error"] == "unsupported_media_type" and "Content-Type" in err["message"]
        assert "application/json" in err["message"]
        assert ("missing" if ctype is None else ctype) in err["message"]
        assert err["detail"][0]["field"] == "Content-Type"


def test_json_media_types_are_read_as_json(client: TestClient) -> None:
    # application/*+json is JSON to FastAPI too: such a body reaches validation (here: the misspelt field)
    body = json.dumps(_misspelt("strategy", "strategi")).encode()
    for ctype in ("application/json", "application/json; charset=utf-8", "application/merge-patch+json"):
        r = client.post("/v1/plans", content=body, headers={"content-type": ctype})
        assert r.status_code == 422 and r.json()["detail"][0]["field"] == "strategi", (ctype, r.text[:300])


def test_415_is_documented(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    for path in ("/v1/plans", "/v1/budgets", "/v1/comparisons"):
        assert "415" in spec["paths"][path]["post"]["responses"], path
