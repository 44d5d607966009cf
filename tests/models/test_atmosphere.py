"""Tests of models.atmosphere against outside authorities: the NRLMSIS reference outputs shipped
with pymsis, Vallado's Table 8-4, and direct NRLMSIS calls for the interpolated table."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from models.atmosphere import (
    EXPONENTIAL_TABLE_SI,
    DensityTable,
    build_density_table,
    exponential_density,
    msis_density,
    sso_point,
    uniform_alt_grid,
    uniform_u_grid,
)
from models.errors import InputError
from models.spaceweather import constant, preset

float32_rtol = 1e-5  # pymsis computes in single precision
printed_4_digits_rtol = 2e-3  # reference files print 4 significant digits (last one unreliable)
one_percent = 0.01
CBERS_INCLINATION_RAD = math.radians(98.504)  # DESIGN.md: CBERS-3/4 nominal orbit
CBERS_LTAN_H = 22.5  # descending node at 10:30 local time -> ascending node 22:30

# --- NRLMSIS reference values --------------------------------------------------------------------
# pymsis tests/test_msis.py (pymsis 0.13): 2010-01-01T12:00, lon 0, lat 0, 200 km, F10.7 = F10.7a = 150,
# ap = 3 -> total mass density (kg/m^3)
PYMSIS_POINT = (np.datetime64("2010-01-01T12:00"), 0.0, 0.0, 200.0, 150.0, 150.0, 3.0)
PYMSIS_RHO = {2.1: 2.466441e-10, 0: 2.790941e-10}

# First rows of NRLMSIS 2.1's msis2.1_test_ref_dp.txt (Emmert et al. 2021 distribution, shipped in
# pymsis/tests): iyd sec alt glat glong stl f107a f107 Ap ... rho (g/cm^3). Used if the file is absent.
REF21_ROWS = """\
  70178  64800    0.2   50.0   55.0  21.67  153.3  146.5   35.0 0.1160E-02
  70022  64800    0.6  -15.0   35.0  20.33  163.8  182.8    5.0 0.1100E-02
  70280  43200    0.8  -10.0  160.0  22.67  149.4  128.1    4.0 0.1085E-02
  70305  21600    1.0  -65.0  230.0  21.33  155.9  171.1    2.0 0.1160E-02
"""


def _parse_ref(lines, rho_col):
    rows = [ln.split() for ln in lines if ln.strip() and not ln.lstrip().startswith("iyd")]
    iyd = np.array([int(r[0]) for r in rows])
    year = 1900 + iyd // 1000
    year = np.where(year < 1960, year + 100, year)
    doy = iyd % 1000
    sec = np.array([float(r[1]) for r in rows])
    dates = (year - 1970).astype("datetime64[Y]") + (doy - 1).astype("timedelta64[D]")
    dates = dates.astype("datetime64[s]") + sec.astype("timedelta64[s]")
    col = lambda k: np.array([float(r[k]) for r in rows])  # noqa: E731
    # alt glat glong | f107a f107 Ap | rho g/cm^3 -> kg/m^3
    return dates, col(2), col(3), col(4), col(7), col(6), col(8), col(rho_col) * 1e3


def _ref_file(version):
    import pymsis

    return Path(pymsis.__file__).parent / "tests" / f"msis{version}_test_ref_dp.txt"


@pytest.mark.parametrize("version", [2.1, 2.0])
def test_msis_reproduces_reference_file(version):
    path = _ref_file(f"{version:.1f}")
    if not path.exists():
        pytest.skip(f"{path} not shipped with this pymsis build (embedded rows are tested separately)")
    lines = path.read_text().splitlines()
    header = lines[0].split()
    dates, alt, lat, lon, f107, f107a, ap, rho_ref = _parse_ref(lines, header.index("rho"))
    assert dates.size >= 100
    rho = msis_density(dates, lat, lon, alt, f107, f107a, ap, version=version)
    np.testing.assert_allclose(rho, rho_ref, rtol=printed_4_digits_rtol)


def test_msis_reproduces_embedded_reference_rows():
    dates, alt, lat, lon, f107, f107a, ap, rho_ref = _parse_ref(REF21_ROWS.splitlines(), 9)
    rho = msis_density(dates, lat, lon, alt, f107, f107a, ap)
    np.testing.assert_allclose(rho, rho_ref, rtol=printed_4_digits_rtol)


@pytest.mark.parametrize("version", [2.1, 0])
def test_msis_pymsis_unit_point(version):
    date, lon, lat, alt, f107, f107a, ap = PYMSIS_POINT
    rho = msis_density(date, lat, lon, alt, f107, f107a, ap, version=version)
    assert rho.shape == ()
    assert float(rho) == pytest.approx(PYMSIS_RHO[version], rel=float32_rtol)


def test_msis_broadcasts_and_accepts_aware_datetimes():
    alts = np.array([300.0, 500.0, 700.0])
    rho = msis_density(datetime(2010, 1, 1, 12, tzinfo=UTC), 0.0, 0.0, alts, 150.0, 150.0, 3.0)
    assert rho.shape == (3,) and np.all(np.diff(rho) < 0)
    grid = msis_density(np.datetime64("2010-01-01T12:00"), np.array([-30.0, 0.0, 30.0])[:, None], 0.0,
                        alts[None, :], 150.0, 150.0, 3.0)
    assert grid.shape == (3, 3)
    np.testing.assert_allclose(grid[1], rho, rtol=float32_rtol)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"f107_sfu": 0.0}, r"f107_sfu = 0\.0 .*50\.\.400 sfu"),
        ({"f107_sfu": 700.0}, r"f107_sfu = 700\.0 .*50\.\.400 sfu"),
        ({"f107a_sfu": math.nan}, r"f107a_sfu = nan .*not finite.*50\.\.400 sfu"),
        ({"ap": -5.0}, r"ap = -5\.0 .*0\.\.400"),
        ({"alt_km": 1200.0}, r"alt_km = 1200\.0 .*0\.\.1000 km"),
        ({"alt_km": -1.0}, r"alt_km = -1\.0 .*0\.\.1000 km"),
        ({"lat_deg": 95.0}, r"lat_deg = 95\.0 .*-90\.\.90 deg"),
        ({"version": 1}, r"version = 1 is not one of 0"),
        ({"dates": np.datetime64("NaT")}, r"dates: NaT"),
    ],
)
def test_msis_rejects_bad_input(kwargs, pattern):
    args = {"dates": PYMSIS_POINT[0], "lat_deg": 0.0, "lon_deg": 0.0, "alt_km": 400.0, "f107_sfu": 150.0,
            "f107a_sfu": 150.0, "ap": 3.0}
    args.update(kwargs)
    with pytest.raises(InputError, match=pattern):
        msis_density(**args)


# --- Vallado's exponential model -------------------------------------------------------------------
# Vallado, Fundamentals of Astrodynamics and Applications, 4th ed., Table 8-4: (h0 km, rho0 kg/m^3, H km)
VALLADO_8_4 = [
    (0, 1.225, 7.249), (25, 3.899e-2, 6.349), (30, 1.774e-2, 6.682), (40, 3.972e-3, 7.554),
    (50, 1.057e-3, 8.382), (60, 3.206e-4, 7.714), (70, 8.770e-5, 6.549), (80, 1.905e-5, 5.799),
    (90, 3.396e-6, 5.382), (100, 5.297e-7, 5.877), (110, 9.661e-8, 7.263), (120, 2.438e-8, 9.473),
    (130, 8.484e-9, 12.636), (140, 3.845e-9, 16.149), (150, 2.070e-9, 22.523), (180, 5.464e-10, 29.740),
    (200, 2.789e-10, 37.105), (250, 7.248e-11, 45.546), (300, 2.418e-11, 53.628), (350, 9.518e-12, 53.298),
    (400, 3.725e-12, 58.515), (450, 1.585e-12, 60.828), (500, 6.967e-13, 63.822), (600, 1.454e-13, 71.835),
    (700, 3.614e-14, 88.667), (800, 1.170e-14, 124.64), (900, 5.245e-15, 181.05), (1000, 3.019e-15, 268.00),
]


def test_exponential_matches_vallado_base_altitudes():
    h0 = np.array([r[0] for r in VALLADO_8_4]) * 1e3
    rho0 = np.array([r[1] for r in VALLADO_8_4])
    np.testing.assert_allclose(exponential_density(h0), rho0, rtol=1e-12)
    np.testing.assert_allclose(EXPONENTIAL_TABLE_SI[:, 2], [r[2] * 1e3 for r in VALLADO_8_4])


def test_exponential_between_base_altitudes():
    # 750 km lies in the 700 km band: rho0 exp(-(h - h0)/H)
    assert float(exponential_density(750e3)) == pytest.approx(3.614e-14 * math.exp(-50.0 / 88.667), rel=1e-12)
    # Vallado's scale heights make the model continuous across band edges (checks every row for typos)
    for (h0, _, _), (h1, rho1, _) in zip(VALLADO_8_4[:-1], VALLADO_8_4[1:], strict=True):
        below = float(exponential_density(h1 * 1e3 - 1e-3))
        assert below == pytest.approx(rho1, rel=2e-3), f"band {h0}..{h1} km"
    h = np.linspace(0.0, 1000e3, 2001)
    assert np.all(np.diff(exponential_density(h)) < 0)
    assert exponential_density(np.zeros((2, 3))).shape == (2, 3)
    with pytest.raises(InputError, match=r"alt_m = 1100000\.0 .*0\.\.1e\+06 m"):
        exponential_density(1.1e6)


# --- density table ---------------------------------------------------------------------------------


def test_sso_geometry():
    u = np.array([0.0, np.pi / 2, np.pi, 3 * np.pi / 2])
    lat, lst = sso_point(CBERS_INCLINATION_RAD, CBERS_LTAN_H, u)
    np.testing.assert_allclose(lat, [0.0, 180.0 - 98.504, 0.0, -(180.0 - 98.504)], atol=1e-12)
    # ascending node at 22:30, descending node at 10:30 (CBERS)
    assert lst[0] == pytest.approx(22.5) and lst[2] == pytest.approx(10.5)
    # retrograde orbit: local time decreases past the north pole, by 6 h at the pole
    assert lst[1] == pytest.approx(16.5)


def test_longitude_convention_matches_msis_local_time():
    # The table places each point at longitude 15 deg * (LST - 12) at 12:00 UT. NRLMSIS defines local
    # solar time as STL = UT/3600 + glong/15 (reference file columns sec, glong, stl).
    lines = REF21_ROWS.splitlines()
    path = _ref_file("2.1")
    if path.exists():
        lines = path.read_text().splitlines()[1:]
    rows = np.array([[float(x) for x in ln.split()[1:6]] for ln in lines if ln.strip()])
    sec, glong, stl = rows[:, 0], rows[:, 3], rows[:, 4]
    diff = np.mod(sec / 3600.0 + glong / 15.0 - stl + 12.0, 24.0) - 12.0
    assert np.max(np.abs(diff)) < 0.011  # stl printed with 2 decimals
    # hence at UT = 12 h the longitude 15 (LST - 12) has local time LST
    lst = np.array([0.0, 6.0, 12.0, 18.0, 23.5])
    np.testing.assert_allclose(np.mod(12.0 + 15.0 * (lst - 12.0) / 15.0, 24.0), lst)


@pytest.fixture(scope="module")
def fine_table():
    prof = preset("critical", days=8)
    tab = build_density_table(prof, CBERS_INCLINATION_RAD, CBERS_LTAN_H, uniform_u_grid(72),
                              uniform_alt_grid(650e3, 850e3, 21))
    return prof, tab


def test_table_arrays_for_compiled_kernel(fine_table):
    _, tab = fine_table
    for arr in (tab.log_rho, tab.u_grid_rad, tab.alt_grid_m):
        assert arr.dtype == np.float64 and arr.flags.c_contiguous and not arr.flags.writeable
    assert tab.log_rho.shape == (8, 72, 21)
    assert tab.du_rad == pytest.approx(2 * np.pi / 72) and tab.dalt_m == pytest.approx(10e3)
    prov = tab.provenance()
    assert prov["model"] == "NRLMSIS 2.1" and prov["space_weather"]["name"] == "critical"
    assert prov["space_weather"]["f107"]["synthetic"] == 8


def test_table_interpolation_vs_direct_msis(fine_table):
    prof, tab = fine_table
    rng = np.random.default_rng(20240601)
    n = 400
    d = rng.integers(0, prof.n_days, n)
    u = rng.uniform(0.0, 2 * np.pi, n)
    h = rng.uniform(650e3, 850e3, n)
    lat, lst = sso_point(CBERS_INCLINATION_RAD, CBERS_LTAN_H, u)
    dates = np.datetime64("2001-01-01T12:00") + d.astype("timedelta64[D]")
    f107_prev = prof.f107_sfu[np.maximum(d - 1, 0)]
    direct = msis_density(dates, lat, 15.0 * (lst - 12.0), h / 1e3, f107_prev, prof.f107a_sfu[d],
                          prof.ap_daily_mean[d])
    np.testing.assert_allclose(tab.density(d, u, h), direct, rtol=one_percent)


def test_table_nodes_periodicity_and_bounds(fine_table):
    _, tab = fine_table
    d = np.array([0, 3, 7])
    k = np.array([0, 35, 71])
    j = np.array([0, 10, 20])
    np.testing.assert_allclose(tab.log_density(d, tab.u_grid_rad[k], tab.alt_grid_m[j]), tab.log_rho[d, k, j],
                               rtol=0, atol=1e-12)
    u = np.array([0.1, 3.0, 6.2])
    np.testing.assert_allclose(tab.log_density(2, u + 2 * np.pi, 700e3),
                               tab.log_density(2, u - 2 * np.pi, 700e3), atol=1e-9)
    # wrap between the last node and 2 pi
    u_mid = 0.5 * (tab.u_grid_rad[-1] + 2 * np.pi)
    expected = 0.5 * (tab.log_rho[1, -1, 5] + tab.log_rho[1, 0, 5])
    assert float(tab.log_density(1, u_mid, tab.alt_grid_m[5])) == pytest.approx(expected, abs=1e-12)
    with pytest.raises(InputError, match=r"alt_m = 900000\.0 .*650000\.\.850000 m"):
        tab.log_density(0, 0.0, 900e3)
    with pytest.raises(InputError, match=r"day = 8 .*0\.\.7"):
        tab.log_density(8, 0.0, 700e3)


def test_table_uses_previous_day_f107():
    # F10.7 jumps from 100 to 250 on day 2: the table's day 2 must still see 100 (MSIS's f107 is the
    # previous day's flux), day 3 sees 250.
    base = constant(100.0, 2.0, days=5)
    f = np.array([100.0, 100.0, 250.0, 250.0, 250.0])
    prof = base.with_f107(f, f107a_sfu=np.full(5, 150.0))
    u = uniform_u_grid(12)
    alt = uniform_alt_grid(700e3, 800e3, 3)
    tab = build_density_table(prof, CBERS_INCLINATION_RAD, CBERS_LTAN_H, u, alt)
    lat, lst = sso_point(CBERS_INCLINATION_RAD, CBERS_LTAN_H, u)
    for day, f_prev in ((0, 100.0), (2, 100.0), (3, 250.0)):
        date = np.datetime64("2001-01-01T12:00") + np.timedelta64(day, "D")
        direct = msis_density(date, lat[:, None], 15.0 * (lst[:, None] - 12.0), alt[None, :] / 1e3, f_prev,
                              150.0, prof.ap_daily_mean[day])
        np.testing.assert_allclose(np.exp(tab.log_rho[day]), direct, rtol=float32_rtol)
    assert np.all(tab.log_rho[3] > tab.log_rho[2] + 0.1)


def test_table_is_one_pymsis_call(monkeypatch):
    import pymsis

    calls = []
    real = pymsis.calculate

    def counting(*args, **kwargs):
        calls.append(np.size(args[0]))
        return real(*args, **kwargs)

    monkeypatch.setattr(pymsis, "calculate", counting)
    build_density_table(preset("moderate", days=20), CBERS_INCLINATION_RAD, CBERS_LTAN_H, uniform_u_grid(24),
                        uniform_alt_grid(700e3, 800e3, 11))
    assert calls == [20 * 24 * 11]


def test_table_rejects_bad_grids():
    prof = preset("quiet", days=2)
    inc, ltan = CBERS_INCLINATION_RAD, CBERS_LTAN_H
    alt = uniform_alt_grid(700e3, 800e3, 3)
    with pytest.raises(InputError, match=r"u_grid_rad: must be uniform over \[0, 2 pi\)"):
        build_density_table(prof, inc, ltan, np.linspace(0.0, 2 * np.pi, 24), alt)
    with pytest.raises(InputError, match="alt_grid_m: must be increasing and uniform"):
        build_density_table(prof, inc, ltan, uniform_u_grid(8), np.array([700e3, 720e3, 800e3]))
    with pytest.raises(InputError, match=r"alt_grid_m = .*0\.\.1e\+06 m"):
        build_density_table(prof, inc, ltan, uniform_u_grid(8), uniform_alt_grid(900e3, 1100e3, 3))
    with pytest.raises(InputError, match=r"ltan_h = 25 .*0\.\.24 h"):
        build_density_table(prof, inc, 25, uniform_u_grid(8), alt)
    with pytest.raises(InputError, match=r"inclination_rad = 4\.0 .*0\.\.pi"):
        build_density_table(prof, 4.0, ltan, uniform_u_grid(8), alt)
    with pytest.raises(InputError, match=r"log_rho: shape"):
        DensityTable(log_rho=np.zeros((1, 3, 3)), u_grid_rad=uniform_u_grid(8), alt_grid_m=alt,
                     start=prof.start, inclination_rad=inc, ltan_h=ltan, model="x", model_version=2.1)


def test_model_versions_differ():
    prof = preset("moderate", days=2)
    args = (prof, CBERS_INCLINATION_RAD, CBERS_LTAN_H, uniform_u_grid(8), uniform_alt_grid(700e3, 800e3, 2))
    t21 = build_density_table(*args)
    t00 = build_density_table(*args, version=0)
    assert t00.model == "NRLMSISE-00" and t21.model == "NRLMSIS 2.1"
    ratio = np.exp(t00.log_rho - t21.log_rho)
    assert np.all((ratio > 0.3) & (ratio < 3.0)) and not np.allclose(ratio, 1.0, rtol=0.01)



def test_density_source_cache_follows_the_profile_values() -> None:
    """models.truth keeps built NRLMSIS tables per process (a plan's strategy, verifier and rehearsal share one).
    The same days give the same table without a new pymsis call; one day's F10.7 or ap changed, or another
    orbit's local time, give a new table that differs from the cached one where NRLMSIS says it must."""
    from models import truth
    from models.reference import design_reference

    ref = design_reference(14, 9, 26, 10.5)
    epoch = datetime(2003, 3, 1, tzinfo=UTC)
    prof = preset("moderate", epoch, 6)
    a = truth.build_density_source(prof, ref, epoch)
    b = truth.build_density_source(preset("moderate", epoch, 6), ref, epoch)  # equal values, another object
    assert b.logrho is a.logrho
    f107 = np.array(prof.f107_sfu)
    f107[3] *= 1.5
    ap = np.array(prof.ap)
    ap[2] += 50.0
    for other, day in ((prof.replace(f107_sfu=f107), 3), (prof.replace(ap=ap), 2)):
        c = truth.build_density_source(other, ref, epoch)
        assert c.logrho is not a.logrho
        # more flux or storm: denser on that day or the next (NRLMSIS reads the previous day's F10.7, the ap history)
        assert np.mean(c.logrho[day:day + 2]) > np.mean(a.logrho[day:day + 2]) + 1e-3
        assert np.array_equal(c.logrho[0], a.logrho[0])  # the days before are the same
    evening = truth.build_density_source(prof, design_reference(14, 9, 26, 22.5), epoch)
    assert not np.array_equal(evening.logrho, a.logrho)
