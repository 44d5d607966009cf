"""Chained budget periods (issue 20): a period starts from the state the previous one left, including its mean
semi-major-axis offset (``OnReferenceState.mean_a_offset_m``). The check is independent of the offset's own code
path: the one-orbit average of the osculating a (``models.truth.mean_elements_numerical``, a numerical average
of the truth's conservative propagation) moves by the offset."""

from __future__ import annotations

import pytest

from analytics.case import build_case
from analytics.schema import PlanRequest
from models.propagator import ForceModel, TruthPropagator
from models.satellite import preset
from models.truth import mean_elements_numerical

one_metre = 1.0  # m


def test_mean_a_offset_moves_the_averaged_osculating_a() -> None:
    base = {"horizon_days": 1.0, "initial_state": {"kind": "on_reference", "drift_m": 120.0}}
    c0 = build_case(PlanRequest.model_validate(base), with_profile=False)
    c1 = build_case(PlanRequest.model_validate({**base, "initial_state": {**base["initial_state"],
                                                                         "mean_a_offset_m": 250.0}}),
                    with_profile=False)
    assert c1.mean0.a_m - c0.mean0.a_m == pytest.approx(250.0, abs=1e-9)
    assert c1.drift0_m == c0.drift0_m == 120.0
    cons = TruthPropagator(ForceModel(zonal_degree=6, drag="none", third_body=False), preset("cbers"), c0.epoch)
    a0 = mean_elements_numerical(cons, c0.y0).a_m
    a1 = mean_elements_numerical(cons, c1.y0).a_m
    assert a1 - a0 == pytest.approx(250.0, abs=one_metre)
