"""The analytic Sun and Moon of ``models/ephemeris.py`` against JPL's DE421 ephemeris (outside reference).

DE421 (Folkner, Williams & Boggs 2008, JPL IOM 343R-08-003) ships in the ``skyfield-data`` package and is read
with Skyfield (Rhodes, ASCL 1907.024). Skyfield's positions are in the ICRF (GCRS for geocentric vectors), which
agrees with the mean equator and equinox of J2000 (EME2000, the frame of ``models.ephemeris``) to ≈ 20 mas —
three orders of magnitude below the thresholds here, so no frame bias is applied. The comparison uses
*geometric* geocentric positions (``(body − earth).at(t)``): the third-body accelerations need the instantaneous
position, not the light-time-corrected or aberrated one.

Sampling: every 2.5 days over 2001-2002 (TT), 293 epochs, the years of the Galski & Orlando cases.

Measured (2026-12, this file's helpers; the figures of issue 21):

* Sun, with M&G's ``+1.3972° T`` precession term (referring the longitude to the equinox *of date*): 88.6″ rms,
  growing ≈ 50″ a year (66.5″ rms over 2001, 106.2″ over 2002). Without it: 19.6″ rms, 42.8″ max; range
  0.003 % rms. The remaining error is the truncation of M&G's series (their stated ~0.1-1 % / 0.01-0.2°).
* Moon (M&G Eq 3.48, whose ``−1.3972° T`` is the correct step from date to J2000): 81.8″ rms, 263″ max; range
  0.050 % rms, 0.127 % max.

Thresholds are the measured figures with a stated margin: Sun < 30″ rms (1.5×; the erroneous term gives 88″, so
the test fails with it), Sun drift between the two years < 20″ (the term gives 40″); Moon < 120″ rms (1.5×),
range < 0.2 % max (1.5×).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import numpy.typing as npt
import pytest

from models.ephemeris import moon_position_m, sun_position_m

JD_TT_2001 = 2451910.5  # 2001-01-01 00:00 TT
STEP_DAYS = 2.5
SPAN_DAYS = 730.0
ARCSEC_PER_RAD = 180.0 * 3600.0 / math.pi

SUN_RMS_MAX_ARCSEC = 30.0  # measured 19.6″ (88.6″ with the +1.3972° T term)
SUN_YEAR_DRIFT_MAX_ARCSEC = 20.0  # 2002 rms − 2001 rms; measured 8.6″ (39.7″ with the term)
MOON_RMS_MAX_ARCSEC = 120.0  # measured 81.8″
MOON_RANGE_MAX = 2.0e-3  # relative; measured 1.27e-3


@pytest.fixture(scope="module")
def de421() -> dict[str, npt.NDArray[np.float64]]:
    """Geometric geocentric ICRF positions (m) of the Sun and the Moon from DE421 at the test epochs."""
    with warnings.catch_warnings():
        # skyfield-data warns that its bundled Earth-orientation file (finals2000A.all) is old; the TT
        # timescale and the DE421 positions used here do not read it
        warnings.simplefilter("ignore", RuntimeWarning)
        from skyfield.api import Loader
        from skyfield_data import get_skyfield_data_path

        load = Loader(get_skyfield_data_path(), expire=False, verbose=False)
        eph = load("de421.bsp")
        ts = load.timescale(builtin=True)
    jd = JD_TT_2001 + np.arange(0.0, SPAN_DAYS + 1e-9, STEP_DAYS)
    t = ts.tt_jd(jd)
    earth = eph["earth"]
    return {"jd": jd, "sun": (eph["sun"] - earth).at(t).position.m.T, "moon": (eph["moon"] - earth).at(t).position.m.T}


def _angles_arcsec(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    dot = np.sum(a * b, axis=1)
    return np.asarray(np.arctan2(cross, dot) * ARCSEC_PER_RAD)


def _rms(x: npt.NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(x * x)))


def test_sun_direction_and_range_match_de421_in_eme2000(de421: dict[str, npt.NDArray[np.float64]]) -> None:
    jd = de421["jd"]
    ana = np.array([sun_position_m(float(j)) for j in jd])
    err = _angles_arcsec(ana, de421["sun"])
    first = jd < JD_TT_2001 + 365.0
    assert _rms(err) < SUN_RMS_MAX_ARCSEC, f"Sun rms {_rms(err):.1f} arcsec vs DE421"
    # a frame rotation growing with time (a precession term) shows as a growing error
    drift = _rms(err[~first]) - _rms(err[first])
    assert abs(drift) < SUN_YEAR_DRIFT_MAX_ARCSEC, f"Sun error grows by {drift:.1f} arcsec from 2001 to 2002"
    rel = np.linalg.norm(ana, axis=1) / np.linalg.norm(de421["sun"], axis=1) - 1.0
    assert float(np.max(np.abs(rel))) < 2e-4  # measured 6.5e-5 (M&G: ~0.1 % or better)


def test_moon_direction_and_range_match_de421_in_eme2000(de421: dict[str, npt.NDArray[np.float64]]) -> None:
    ana = np.array([moon_position_m(float(j)) for j in de421["jd"]])
    err = _angles_arcsec(ana, de421["moon"])
    assert _rms(err) < MOON_RMS_MAX_ARCSEC, f"Moon rms {_rms(err):.1f} arcsec vs DE421"
    rel = np.linalg.norm(ana, axis=1) / np.linalg.norm(de421["moon"], axis=1) - 1.0
    assert float(np.max(np.abs(rel))) < MOON_RANGE_MAX, f"Moon range error {float(np.max(np.abs(rel))):.2e}"
