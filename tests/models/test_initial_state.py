"""Tests of models.initial_state against published conversions.

* Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., Example 3-15 / Table 3-6
  (IAU-76/FK5 reduction, 2004-04-06 07:51:28.386009 UTC, JD_TT 2453101.828154745):
  r_TEME = (5094.18016210, 6127.64465950, 6380.34453270) km,
  v_TEME = (-4.7461314870, 0.7858180410, 5.5319312880) km/s ->
  J2000 (no EOP corrections)   r = (5102.5096, 6123.01152, 6378.1363) km,
                                v = (-4.7432196, 0.7905366, 5.53375619) km/s;
  with ddpsi = -0.052195", ddeps = -0.003875" ("GCRF")
                                r = (5102.50895790, 6123.01140070, 6378.13692820) km,
                                v = (-4.7432201570, 0.7905364970, 5.5337557270) km/s.
* Vallado, Crawford, Hujsak & Kelso 2006, "Revisiting Spacetrack Report #3" (AIAA 2006-6753), test
  case 00005 at t = 0: r_TEME = (7022.46529266, -1400.08296755, 0.03995155) km,
  v_TEME = (1.893841015, 6.405893759, 4.534807250) km/s.
* IERS Conventions (2010) eq. 5.21: frame bias d_alpha0 = -14.6 mas, xi0 = -16.617 mas, eta0 = -6.819 mas.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
import pytest

from models import initial_state as ist
from models.errors import InputError

MAS = math.pi / 180.0 / 3600.0e3  # rad per milliarcsecond
EX315_EPOCH = datetime(2004, 4, 6, 7, 51, 28, 386009, tzinfo=UTC)
R_TEME_KM = np.array([5094.18016210, 6127.64465950, 6380.34453270])
V_TEME_KMS = np.array([-4.7461314870, 0.7858180410, 5.5319312880])
R_J2000_KM = np.array([5102.50960000, 6123.01152000, 6378.13630000])
V_J2000_KMS = np.array([-4.7432196000, 0.7905366000, 5.5337561900])
R_GCRF_KM = np.array([5102.50895790, 6123.01140070, 6378.13692820])
V_GCRF_KMS = np.array([-4.7432201570, 0.7905364970, 5.5337557270])
# Stated accuracy: our IAU-76/80 (ERFA) reduction reproduces Vallado's vectors to 0.1 m and 0.1 mm/s
# (measured 7 cm and 0.04 mm/s: ~2 mas, the nutation series' implementation differences).
ten_centimetres_km = 1e-4
a_tenth_mm_per_s_kms = 1e-7

TLE_00005 = ("1 00005U 58002B   00179.78495062  .00000023  00000-0  28098-4 0  4753\n"
             "2 00005  34.2682 348.7242 1859667 331.7664  19.3264 10.82419157413667")


def test_tt_of_example_3_15():
    d1, d2 = ist.tt_jd(EX315_EPOCH)  # UTC + 32 s leap + 32.184 s
    assert d1 + d2 == pytest.approx(2453101.828154745, abs=1e-9)


def test_teme_to_j2000_vallado_example_3_15():
    m = ist.teme_to_eme2000_matrix(EX315_EPOCH)
    np.testing.assert_allclose(m @ R_TEME_KM, R_J2000_KM, atol=ten_centimetres_km)
    np.testing.assert_allclose(m @ V_TEME_KMS, V_J2000_KMS, atol=a_tenth_mm_per_s_kms)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-15)  # a rotation


def test_teme_to_gcrf_with_pole_offsets_vallado_example_3_15():
    m = ist.teme_to_eme2000_matrix(EX315_EPOCH, ddpsi_rad=-52.195 * MAS, ddeps_rad=-3.875 * MAS)
    np.testing.assert_allclose(m @ R_TEME_KM, R_GCRF_KM, atol=ten_centimetres_km)
    np.testing.assert_allclose(m @ V_TEME_KMS, V_GCRF_KMS, atol=a_tenth_mm_per_s_kms)


def test_frame_bias_iers_2010():
    b = ist.gcrf_to_eme2000_matrix(EX315_EPOCH)
    assert b[0, 1] == pytest.approx(-14.6 * MAS, rel=1e-3)
    assert b[0, 2] == pytest.approx(16.617 * MAS, rel=1e-3)
    assert b[1, 2] == pytest.approx(6.819 * MAS, rel=1e-3)


def test_sgp4_00005_at_epoch_vallado_2006():
    t, r, v = ist.teme_from_tle(TLE_00005)
    assert t == datetime(2000, 6, 27, 18, 50, 19, 733568, tzinfo=UTC)  # day 179.78495062 of 2000
    np.testing.assert_allclose(r / 1e3, [7022.46529266, -1400.08296755, 0.03995155], atol=1e-8)
    np.testing.assert_allclose(v / 1e3, [1.893841015, 6.405893759, 4.534807250], atol=1e-9)


def test_state_from_tle_is_sgp4_then_teme_to_eme2000():
    s = ist.state_from_tle("VANGUARD 1\n" + TLE_00005, epoch=datetime(2000, 6, 28, tzinfo=UTC))
    t, r, v = ist.teme_from_tle(TLE_00005, epoch=datetime(2000, 6, 28, tzinfo=UTC))
    m = ist.teme_to_eme2000_matrix(t)
    np.testing.assert_allclose(s.r_eci_m, m @ r)
    np.testing.assert_allclose(s.v_eci_mps, m @ v)
    # the rotation moves a LEO position by the precession since J2000 (0.5 yr: ~25" ~ 0.9 km) -- not zero
    assert 100.0 < float(np.linalg.norm(s.r_eci_m - r)) < 2000.0
    assert "VANGUARD 1" in s.source and "satellite 00005" in s.source and s.frame == "EME2000"


@pytest.mark.parametrize(("tle", "match"), [
    (TLE_00005.replace("4753", "4754"), "TLE line 1: checksum .* is 4, the line's digits give 3"),
    (TLE_00005.replace("2 00005", "2 00006").replace("413667", "413668"),
     "line 1 is satellite 00005, line 2 satellite 00006"),
    (TLE_00005.splitlines()[0], "1 non-empty lines"),
    (TLE_00005[:60] + "\n" + TLE_00005.splitlines()[1], "TLE line 1: must start with '1 ' and hold 69 columns"),
])
def test_tle_errors(tle, match):
    with pytest.raises(InputError, match=match):
        ist.state_from_tle(tle)


def _opm(frame: str = "TEME", time_system: str = "UTC", epoch: str = "2004-04-06T07:51:28.386009",
         extra: str = "", x_unit: str = "[km]") -> str:
    r, v = R_TEME_KM, V_TEME_KMS
    return f"""CCSDS_OPM_VERS = 3.0
CREATION_DATE = 2026-12-18T00:00:00
ORIGINATOR = TEST

OBJECT_NAME = TEST
OBJECT_ID = 2004-001A
CENTER_NAME = EARTH
REF_FRAME = {frame}
TIME_SYSTEM = {time_system}

COMMENT state vector
EPOCH = {epoch}
X = {r[0]:.8f} {x_unit}
Y = {r[1]:.8f} [km]
Z = {r[2]:.8f} [km]
X_DOT = {v[0]:.10f} [km/s]
Y_DOT = {v[1]:.10f} [km/s]
Z_DOT = {v[2]:.10f} [km/s]
{extra}"""


def test_opm_teme_state_to_eme2000():
    s = ist.state_from_opm(_opm())
    assert s.epoch == EX315_EPOCH
    np.testing.assert_allclose(s.r_eci_m / 1e3, R_J2000_KM, atol=ten_centimetres_km)
    np.testing.assert_allclose(s.v_eci_mps / 1e3, V_J2000_KMS, atol=a_tenth_mm_per_s_kms)
    assert "REF_FRAME TEME" in s.source


def test_opm_time_systems_and_frames():
    # the same instant in TT: UTC + 32 s + 32.184 s (2004)
    tt = ist.state_from_opm(_opm(time_system="TT", epoch="2004-04-06T07:52:32.570009"))
    assert abs((tt.epoch - EX315_EPOCH).total_seconds()) < 1e-6
    gps = ist.state_from_opm(_opm(time_system="GPS", epoch="2004-097T07:51:41.386009"))  # GPS = UTC + 13 s
    assert abs((gps.epoch - EX315_EPOCH).total_seconds()) < 1e-6
    eme = ist.state_from_opm(_opm(frame="EME2000"))
    np.testing.assert_allclose(eme.r_eci_m / 1e3, R_TEME_KM, atol=1e-12)  # no rotation
    gcrf = ist.state_from_opm(_opm(frame="GCRF"))
    shift = float(np.linalg.norm(gcrf.r_eci_m - eme.r_eci_m))
    assert 0.3 < shift < 1.0  # frame bias ~23 mas at 10,000 km: ~0.8 m


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"frame": "ITRF"}, r"line 8: REF_FRAME = 'ITRF' is not one of"),
    ({"time_system": "UT1"}, r"line 9: TIME_SYSTEM = 'UT1' is not one of UTC, TAI, TT, GPS"),
    ({"x_unit": "[m]"}, r"line 13: X unit \[m\] is not \[km\]"),
    ({"epoch": "2004-04-06 07:51"}, r"line 12: EPOCH = .* is not a CCSDS time"),
    ({"extra": "X = 1.0 [km]"}, r"line 19: X given twice \(first on line 13\)"),
])
def test_opm_errors(kwargs, match):
    with pytest.raises(InputError, match=match):
        ist.state_from_opm(_opm(**kwargs))
    with pytest.raises(InputError, match="Z_DOT is missing"):
        ist.state_from_opm(_opm().replace("Z_DOT", "COMMENT Z_DOT"))


def test_state_from_cartesian_validates():
    s = ist.state_from_cartesian("J2000", EX315_EPOCH, R_TEME_KM * 1e3, V_TEME_KMS * 1e3)
    assert s.as_dict()["frame"] == "EME2000"
    with pytest.raises(InputError, match=r"\|r_eci_m\| = 10208\.2 m is outside .*units: m and m/s"):
        ist.state_from_cartesian("EME2000", EX315_EPOCH, R_TEME_KM, V_TEME_KMS * 1e3)  # km given as m
    with pytest.raises(InputError, match="timezone-aware"):
        ist.state_from_cartesian("EME2000", EX315_EPOCH.replace(tzinfo=None), R_TEME_KM * 1e3, V_TEME_KMS * 1e3)
    with pytest.raises(InputError, match="frame = 'ECEF' is not one of"):
        ist.state_from_cartesian("ECEF", EX315_EPOCH, R_TEME_KM * 1e3, V_TEME_KMS * 1e3)


def test_the_projects_own_opm_parses_back():
    """api/opm.py's plan_to_opm output (the OPM the service writes) read back as an initial state.

    (Imports the api layer: this is the round trip of the project's own file format; the integrator may
    move it to tests/api.)"""
    from api.opm import plan_to_opm
    from api.schemas import PlanRequest
    from api.service import plan_local

    plan = plan_local(PlanRequest.model_validate({"horizon_days": 3.0}))
    s = ist.state_from_opm(plan_to_opm(plan))
    st = plan.initial_state
    assert abs((s.epoch - st.epoch).total_seconds()) <= 5e-4  # written to the millisecond
    np.testing.assert_allclose(s.r_eci_m, st.position_m, atol=0.5e-3)  # km to 6 decimals: 0.5 mm
    np.testing.assert_allclose(s.v_eci_mps, st.velocity_mps, atol=0.5e-6)  # km/s to 9 decimals
