"""Time scales and the Earth's rotation from packaged IERS data (no network): leap seconds (TAI − UTC, ERFA's
table through pyerfa), UT1 − UTC (the IERS values and predictions shipped with skyfield's built-in timescale),
TT, and the rotation from EME2000 (≈ GCRS, 20 mas frame bias) to the Earth-fixed frame (ERFA's IAU 2006/2000A
``c2t06a``; polar motion is neglected: at most ~0.5", 15 m at the equator)."""

from __future__ import annotations

import math
import warnings
from datetime import UTC, datetime
from functools import cache
from typing import Any

import numpy as np
import numpy.typing as npt

TT_MINUS_TAI_S = 32.184  # s, by definition (IAU 1991)
SECONDS_PER_DAY = 86400.0


def tai_minus_utc_s(t: datetime) -> float:
    """Leap seconds TAI − UTC at ``t`` (ERFA's eraDat table; past its last entry the last value)."""
    import erfa

    t = t.astimezone(UTC)
    frac = (t - datetime(t.year, t.month, t.day, tzinfo=UTC)).total_seconds() / SECONDS_PER_DAY
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "dubious year": a date past the table's horizon
        return float(erfa.dat(t.year, t.month, t.day, frac))


def tt_minus_utc_s(t: datetime) -> float:
    """TT − UTC (s) at ``t``: 32.184 s plus the leap seconds."""
    return TT_MINUS_TAI_S + tai_minus_utc_s(t)


@cache
def _timescale() -> Any:
    from skyfield.api import load

    return load.timescale(builtin=True)


def ut1_minus_utc_s(t: datetime) -> float:
    """UT1 − UTC (s) at ``t`` from the IERS data packaged with skyfield (observed, then predicted)."""
    return float(_timescale().from_datetime(t.astimezone(UTC)).dut1)


def _two_part(jd: float) -> tuple[float, float]:
    whole = math.floor(jd)
    return float(whole), float(jd - whole)


def eme2000_to_earth_fixed(t: datetime) -> npt.NDArray[np.float64]:
    """3x3 rotation from EME2000 (≈ GCRS) to the Earth-fixed frame at the UTC instant ``t``."""
    import erfa

    ts = _timescale().from_datetime(t.astimezone(UTC))
    tt1, tt2 = _two_part(float(ts.tt))
    ut1, ut2 = _two_part(float(ts.ut1))
    return np.asarray(erfa.c2t06a(tt1, tt2, ut1, ut2, 0.0, 0.0), dtype=np.float64)
