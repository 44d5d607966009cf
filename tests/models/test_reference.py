"""Reference orbit design against INPE's published CBERS orbit (../shared/reference/cbers.json)."""

from __future__ import annotations

import math

import pytest

from models.errors import InputError
from models.reference import design_reference, parse_local_time

INPE_A_M = 7148865.0  # INPE CBERS-3/4 mission description
INPE_I_DEG = 98.504
TWO_HUNDRED_METRES = 200.0
ONE_HUNDREDTH_DEG = 0.01


def test_cbers_reference_matches_inpe() -> None:
    ref = design_reference(14, 9, 26, parse_local_time("10:30"))
    assert abs(ref.a_m - INPE_A_M) < TWO_HUNDRED_METRES
    assert abs(math.degrees(ref.i_rad) - INPE_I_DEG) < ONE_HUNDREDTH_DEG
    # frozen eccentricity ~1.0e-3 at w = 90 deg (DESIGN.md; INPE quotes 1.1e-3)
    assert ref.ex == 0.0 and 0.95e-3 < ref.ey < 1.1e-3
    # sun-synchronous: node rate = Sun's mean motion, 0.9856 deg/day
    assert math.degrees(ref.raan_dot) * 86400 == pytest.approx(360 / 365.2421897, rel=1e-9)
    # 373 revolutions in 26 nodal days, and INPE's 106.25 km track spacing
    d = ref.to_dict()
    assert d["revolutions_per_cycle"] == 373
    assert d["equator_track_spacing_m"] == pytest.approx(106.25e3, abs=50.0)


def test_first_order_alone_misses_the_inclination() -> None:
    """J2^2 and J4 matter: the first-order design is 0.02 deg off INPE's inclination."""
    ref1 = design_reference(14, 9, 26, 10.5, second_order=False)
    assert abs(math.degrees(ref1.i_rad) - INPE_I_DEG) > ONE_HUNDREDTH_DEG


@pytest.mark.parametrize(
    ("n", "p", "q", "ltdn", "field"),
    [(9, 1, 2, 10.5, "N"), (14, 26, 26, 10.5, "P"), (14, 2, 26, 10.5, "P/Q"), (14, 9, 0, 10.5, "Q"),
     (14, 9, 26, 25.0, "ltdn")],
)
def test_impossible_inputs(n: int, p: int, q: int, ltdn: float, field: str) -> None:
    with pytest.raises(InputError, match=field):
        design_reference(n, p, q, ltdn)


def test_bad_local_time() -> None:
    with pytest.raises(InputError, match="ltdn"):
        parse_local_time("25:99")
