"""Time scales from packaged IERS data (models.timescale) against published values."""

from __future__ import annotations

import math
from datetime import UTC, datetime

import pytest

from models.timescale import eme2000_to_earth_fixed, tai_minus_utc_s, tt_minus_utc_s, ut1_minus_utc_s


@pytest.mark.parametrize("when, leap", [(datetime(2001, 1, 1, tzinfo=UTC), 32.0),  # IERS Bulletin C 16 .. 29
                                        (datetime(2016, 6, 1, tzinfo=UTC), 36.0),  # after 2015-07-01
                                        (datetime(2017, 1, 1, 0, 0, 1, tzinfo=UTC), 37.0)])  # Bulletin C 52
def test_leap_seconds_follow_iers_bulletin_c(when: datetime, leap: float) -> None:
    assert tai_minus_utc_s(when) == leap
    assert tt_minus_utc_s(when) == pytest.approx(leap + 32.184)  # the old code used 69.184 s for every epoch


def test_ut1_minus_utc_is_the_iers_value() -> None:
    # IERS EOP 14 C04: UT1-UTC = +0.0932 s on 2001-01-01 (0h UTC); |UT1-UTC| < 0.9 s always (the leap-second rule)
    assert ut1_minus_utc_s(datetime(2001, 1, 1, tzinfo=UTC)) == pytest.approx(0.0932, abs=0.002)
    for year in (1990, 2005, 2016, 2024):
        assert abs(ut1_minus_utc_s(datetime(year, 6, 1, tzinfo=UTC))) < 0.9


def test_earth_rotation_at_j2000_is_gmst() -> None:
    """Vallado (4th ed.) Eq 3-45: GMST = 280.46061837° at 2000-01-01 12:00 UT1 (UTC + 0.355 s, IERS); the
    EME2000 -> Earth-fixed rotation turns the x axis by -GMST, up to the equation of the equinoxes and the
    0.355 s of UT1 - UTC (together < 0.005°). A 64 s error in the time scale would show as 0.27°."""
    m = eme2000_to_earth_fixed(datetime(2000, 1, 1, 12, 0, 0, tzinfo=UTC))
    x = m @ [1.0, 0.0, 0.0]
    angle = math.degrees(math.atan2(x[1], x[0])) % 360.0
    assert angle == pytest.approx(360.0 - 280.46061837, abs=0.005)
