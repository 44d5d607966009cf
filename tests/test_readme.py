"""The README's service example is what the code answers today (issue 17: README examples must not drift).

It runs docs/examples/plan_request.json through the same path as ``POST /v1/plans`` (``api.service.plan_local``)
and compares the figures the README shows: status, maneuver count, count bound, truth-check and rehearsal
results."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from analytics.schema import PlanRequest
from api.service import plan_local

ROOT = Path(__file__).resolve().parents[1]


def _shown() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("answers `201` with (abridged", 1)[1].split("```", 2)[1]
    return block


def test_readme_plan_example_matches_the_code() -> None:
    shown = _shown()
    req = PlanRequest.model_validate(json.loads((ROOT / "docs/examples/plan_request.json").read_text()))
    res = plan_local(req)
    assert re.search(rf'"status": "{res.status}", "message"', shown), res.status
    assert f'"maneuver_count": {res.summary.maneuver_count},' in shown
    assert f'"count_lower_bound": {res.count_lower_bound},' in shown
    shown_dv = float(re.search(r'"total_dv_mps": ([0-9.]+)', shown).group(1))  # type: ignore[union-attr]
    assert shown_dv == pytest.approx(res.summary.total_dv_mps, abs=2e-4)  # 4 decimals shown; BLAS-level noise
    assert f'"verification": {{"status": "{res.verification.status}"' in shown
    assert f'"rehearsal": {{"status": "{res.rehearsal.status}", "seed": {res.rehearsal.seed}, ' \
           f'"maneuver_count": {res.rehearsal.maneuver_count},' in shown
