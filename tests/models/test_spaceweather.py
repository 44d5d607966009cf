"""Tests of models.spaceweather: presets against Galski & Orlando section 3, CelesTrak history
against published storm indices, the Kp/ap table, and input validation."""

from __future__ import annotations

import json
import math
from datetime import UTC, date, datetime, timedelta

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from models.errors import InputError
from models.spaceweather import (
    SolarProfile,
    ValueFlag,
    ap_from_kp,
    celestrak_coverage,
    centred_mean,
    constant,
    from_celestrak,
    from_csv,
    from_json,
    from_records,
    kp_from_ap,
    preset,
)

one_sfu = 1.0
day_s = 86400.0

# --- Kp <-> ap: Bartels (1957) / NOAA SWPC conversion table -----------------------------------------
# Kp 0o 0+ 1- 1o 1+ 2- 2o 2+ 3- 3o 3+ 4- 4o 4+ 5- 5o 5+ 6- 6o 6+ 7- 7o 7+ 8- 8o 8+ 9- 9o
NOAA_AP = [0, 2, 3, 4, 5, 6, 7, 9, 12, 15, 18, 22, 27, 32, 39, 48, 56, 67, 80, 94, 111, 132, 154, 179,
           207, 236, 300, 400]


def test_kp_ap_table_nodes():
    kp = np.arange(28) / 3.0
    np.testing.assert_allclose(ap_from_kp(kp), NOAA_AP)
    np.testing.assert_allclose(kp_from_ap(NOAA_AP), kp, atol=1e-12)
    assert float(kp_from_ap(15.0)) == pytest.approx(3.0)  # Ap 15 <-> Kp 3o


@given(st.floats(min_value=0.0, max_value=400.0))
def test_kp_ap_roundtrip_and_monotonic(ap):
    kp = float(kp_from_ap(ap))
    assert 0.0 <= kp <= 9.0
    assert float(ap_from_kp(kp)) == pytest.approx(ap, abs=1e-9)
    assert float(kp_from_ap(min(ap + 1.0, 400.0))) >= kp


@pytest.mark.parametrize("bad", [-5.0, 401.0, math.nan])
def test_kp_from_ap_rejects(bad):
    with pytest.raises(InputError, match=r"ap .*0\.\.400"):
        kp_from_ap(bad)


# --- presets: Galski & Orlando, section 3 ---------------------------------------------------------


def _fit_trend_and_27d(f):
    t = np.arange(f.size, dtype=float)
    w = 2 * np.pi * t / 27.0
    A = np.column_stack([np.ones_like(t), t, np.sin(w), np.cos(w)])
    coef, *_ = np.linalg.lstsq(A, f, rcond=None)
    return t, coef


def test_moderate_matches_paper():
    # "a maximum of 165 sfu, in the beginning, and a minimum of 115 sfu, in the end, with 27-day cycle
    # oscillations of about 25 sfu"
    p = preset("moderate")
    assert p.n_days == 366 and p.start == datetime(2001, 1, 1, tzinfo=UTC)
    assert p.f107_sfu[0] == pytest.approx(165.0, abs=0.5 * one_sfu)
    t, coef = _fit_trend_and_27d(p.f107_sfu)
    assert coef[0] == pytest.approx(165.0, abs=one_sfu)
    assert coef[0] + coef[1] * t[-1] == pytest.approx(115.0, abs=one_sfu)
    assert math.hypot(coef[2], coef[3]) == pytest.approx(25.0, abs=0.5 * one_sfu)
    # period of the oscillation: spectral peak of the detrended series
    resid = p.f107_sfu - (coef[0] + coef[1] * t)
    n = 8192
    spec = np.abs(np.fft.rfft(resid, n))
    freq = np.fft.rfftfreq(n, d=1.0)
    period = 1.0 / freq[np.argmax(spec[1:]) + 1]
    assert period == pytest.approx(27.0, abs=0.5)
    assert np.all(p.ap == 15.0) and np.all(p.kp == pytest.approx(3.0))
    assert np.all(p.f107_flag == ValueFlag.SYNTHETIC) and np.all(p.ap_flag == ValueFlag.SYNTHETIC)


def test_moderate_f107a_has_no_edge_effect():
    # 81 days = 3 solar rotations: the centred mean of trend + 27-day sinusoid is exactly the trend,
    # also at the first and last day (the series is extended beyond the ends, not truncated).
    p = preset("moderate")
    t = np.arange(p.n_days)
    trend = 165.0 - 50.0 * t / (p.n_days - 1)
    np.testing.assert_allclose(p.f107a_sfu, trend, atol=1e-9)
    # ... whereas a truncated-window mean of the days alone is biased at the ends
    assert abs(centred_mean(p.f107_sfu)[0] - 165.0) > 2.0


def test_critical_matches_paper():
    # "11-year cycle compressed to one-year, ... maximum of about 300 sfu ... 27-day oscillations ...
    # amplitudes of 80 sfu"; the earlier study's maximum was 360 sfu, lowered by 60 sfu.
    c = preset("critical")
    c360 = preset("critical_360")
    assert c.f107_sfu.max() <= 300.0
    assert c.f107_sfu.max() >= 290.0
    assert c.f107_sfu.min() >= 65.0
    assert abs(int(np.argmax(c.f107_sfu)) - c.n_days // 2) < 30
    assert 350.0 <= c360.f107_sfu.max() <= 360.0
    unclamped = (c.f107_sfu > 65.0) & (c.f107_sfu < 300.0) & (c360.f107_sfu > 65.0)
    np.testing.assert_allclose((c360.f107_sfu - c.f107_sfu)[unclamped], 60.0, atol=1e-9)
    # 27-day oscillation of amplitude 80 about the slow cycle (mid-year, away from the clamps)
    mid = slice(120, 250)
    t = np.arange(c.n_days)[mid]
    slow = 70.0 + 150.0 * np.sin(np.pi * t / c.n_days) ** 2
    osc = c.f107_sfu[mid] - slow
    assert osc.max() == pytest.approx(80.0, abs=1.0) and osc.min() == pytest.approx(-80.0, abs=1.0)
    assert np.all((c.f107a_sfu >= 65.0) & (c.f107a_sfu <= 300.0))


def test_quiet_and_constant():
    q = preset("quiet")
    assert np.all(q.f107_sfu == 70.0) and np.all(q.f107a_sfu == 70.0)
    k = constant(150.0, 3.0, days=10)
    assert k.n_days == 10
    assert np.all(k.f107_sfu == 150.0) and np.all(k.f107a_sfu == 150.0)
    assert np.all(k.kp == 3.0) and np.all(k.ap == 15.0)
    with pytest.raises(InputError, match=r"f107 .*50\.\.400"):
        constant(700.0, 3.0)
    with pytest.raises(InputError, match=r"kp .*0\.\.9"):
        constant(150.0, 10.0)


def test_preset_unknown_name_and_days():
    with pytest.raises(InputError, match="moderate"):
        preset("extreme")
    p = preset("moderate", start=date(2010, 5, 1), days=100)
    assert p.n_days == 100 and p.start == datetime(2010, 5, 1, tzinfo=UTC)
    with pytest.raises(InputError, match="days"):
        preset("moderate", days=0)


# --- profile methods --------------------------------------------------------------------------------


def test_time_lookup_and_coverage():
    p = preset("moderate", days=30)
    assert p.end == datetime(2001, 1, 31, tzinfo=UTC)
    assert p.day_index(0.0) == 0 and p.day_index(day_s - 1e-6) == 0 and p.day_index(day_s) == 1
    assert p.f107_at(2.5 * day_s) == p.f107_sfu[2]
    assert p.f107a_at(2.5 * day_s) == p.f107a_sfu[2]
    varied = p.with_ap(np.tile(np.arange(8.0) * 10.0, (30, 1)))
    assert varied.ap_at(3 * day_s + 7.5 * 3600.0) == 20.0  # 06-09 UT slot
    assert varied.ap_daily_mean[0] == pytest.approx(35.0)
    assert varied.kp_daily_mean[0] == pytest.approx(np.mean(kp_from_ap(np.arange(8.0) * 10.0)))
    with pytest.raises(InputError, match="outside the profile"):
        p.day_index(30 * day_s)
    with pytest.raises(InputError, match="outside the profile"):
        p.f107_at(-1.0)
    p.require_cover(0.0, 30 * day_s)
    with pytest.raises(InputError, match=r"covers 2001-01-01T00:00:00\+00:00\.\.2001-01-31T00:00:00\+00:00 "
                                         r"but the request needs 2001-01-21T00:00:00\+00:00\.\.2001-02-10"):
        p.require_cover(20 * day_s, 40 * day_s)


def test_derived_profiles_and_provenance():
    p = preset("moderate", days=60)
    s = p.slice_days(10, 20)
    assert s.n_days == 20 and s.start == p.start + timedelta(days=10)
    np.testing.assert_array_equal(s.f107_sfu, p.f107_sfu[10:30])
    np.testing.assert_array_equal(s.f107a_sfu, p.f107a_sfu[10:30])
    with pytest.raises(InputError, match="count"):
        p.slice_days(50, 20)
    forecast = p.with_f107(np.full(60, 150.0), name="flat forecast", flag=ValueFlag.PREDICTED)
    assert forecast.name == "flat forecast"
    assert np.all(forecast.f107a_sfu == 150.0)
    assert forecast.provenance()["f107"]["predicted"] == 60
    up = p.shifted(delta_f107_sfu=20.0, delta_ap=5.0)
    np.testing.assert_allclose(up.f107_sfu - p.f107_sfu, 20.0)
    np.testing.assert_allclose(up.f107a_sfu - p.f107a_sfu, 20.0)
    np.testing.assert_allclose(up.ap, 20.0)
    np.testing.assert_allclose(up.kp, float(kp_from_ap(20.0)))
    sc = p.scaled(f107_factor=1.2)
    np.testing.assert_allclose(sc.f107_sfu, 1.2 * p.f107_sfu)
    with pytest.raises(InputError, match=r"f107_sfu .*50\.\.400"):
        p.scaled(f107_factor=3.0)
    prov = p.provenance()
    assert prov["name"] == "moderate" and prov["start"] == "2001-01-01T00:00:00+00:00"
    assert prov["end"] == "2001-03-02T00:00:00+00:00"
    assert prov["f107"] == {"observed": 0, "predicted": 0, "interpolated": 0, "synthetic": 60}


def test_arrays_are_read_only():
    p = preset("quiet", days=3)
    with pytest.raises(ValueError):
        p.f107_sfu[0] = 100.0


# --- validation -------------------------------------------------------------------------------------


def _records(n=5, **override):
    recs = [{"date": (date(2020, 3, 1) + timedelta(days=i)).isoformat(), "f107_sfu": 100.0 + i, "ap": 10.0}
            for i in range(n)]
    for key, (i, v) in override.items():
        recs[i][key] = v
    return recs


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("f107_sfu", 0.0, r"f107_sfu = 0\.0 on 2020-03-03 .*50\.\.400 sfu"),
        ("f107_sfu", 700.0, r"f107_sfu = 700\.0 on 2020-03-03 .*50\.\.400 sfu"),
        ("f107_sfu", math.nan, r"f107_sfu = nan on 2020-03-03 is not finite.*50\.\.400 sfu"),
        ("ap", -5.0, r"ap = -5\.0 on 2020-03-03 .*0\.\.400"),
        ("ap", math.inf, r"ap = inf on 2020-03-03 is not finite.*0\.\.400"),
        ("f107a_sfu", 30.0, r"f107a_sfu .*50\.\.400 sfu"),
    ],
)
def test_records_value_errors(field, value, pattern):
    recs = _records()
    if field == "f107a_sfu":
        for r in recs:
            r["f107a_sfu"] = 100.0
    recs[2][field] = value
    with pytest.raises(InputError, match=pattern):
        from_records(recs)


@pytest.mark.parametrize(
    ("mutate", "pattern"),
    [
        (lambda r: r.insert(3, dict(r[2])), r"date = 2020-03-03 is duplicated .*consecutive days"),
        (lambda r: r.pop(2), r"date = 2020-03-04 .*gap after 2020-03-02.*consecutive days"),
        (lambda r: r.append(dict(r[1])), r"date = 2020-03-02 \(row 5\) comes after 2020-03-05.*increasing"),
        (lambda r: r[1].__setitem__("date", "2020/03/02"), r"date = '2020/03/02' .*YYYY-MM-DD"),
        (lambda r: r[1].pop("ap"), r"ap: missing on 2020-03-02.*0\.\.400"),
        (lambda r: r[1].__setitem__("ap_3h", [1, 2, 3]), r"ap_3h on 2020-03-02 must hold 8 values"),
    ],
)
def test_records_date_and_shape_errors(mutate, pattern):
    recs = _records()
    mutate(recs)
    with pytest.raises(InputError, match=pattern):
        from_records(recs)


def test_direct_construction_errors():
    good = {"name": "x", "start": datetime(2020, 1, 1, tzinfo=UTC), "f107_sfu": np.full(3, 100.0),
            "f107a_sfu": np.full(3, 100.0), "ap": np.full((3, 8), 5.0), "kp": np.full((3, 8), 1.0),
            "f107_flag": np.zeros(3, np.int8), "ap_flag": np.zeros(3, np.int8), "source": "test"}
    SolarProfile(**good)
    with pytest.raises(InputError, match=r"kp = 9\.5 on 2020-01-02 .*0\.\.9"):
        SolarProfile(**{**good, "kp": np.where(np.arange(24).reshape(3, 8) == 9, 9.5, 1.0)})
    with pytest.raises(InputError, match=r"ap: shape \(3, 7\)"):
        SolarProfile(**{**good, "ap": np.full((3, 7), 5.0)})
    with pytest.raises(InputError, match="timezone-aware"):
        SolarProfile(**{**good, "start": datetime(2020, 1, 1)})
    with pytest.raises(InputError, match="midnight"):
        SolarProfile(**{**good, "start": datetime(2020, 1, 1, 6, tzinfo=UTC)})
    with pytest.raises(InputError, match="n >= 1"):
        SolarProfile(**{**good, "f107_sfu": np.zeros(0)})
    with pytest.raises(InputError, match=r"f107_flag = 7 .*0\.\.3"):
        SolarProfile(**{**good, "f107_flag": np.array([0, 7, 0], np.int8)})


# --- CSV / JSON -------------------------------------------------------------------------------------


def test_from_csv_computes_f107a_and_kp(tmp_path):
    n = 120
    f = 120.0 + 30.0 * np.sin(2 * np.pi * np.arange(n) / 27.0)
    lines = ["date,f107_sfu,ap"] + [f"{date(2015, 1, 1) + timedelta(days=i)},{f[i]:.3f},15" for i in range(n)]
    path = tmp_path / "series.csv"
    path.write_text("\n".join(lines) + "\n")
    p = from_csv(path)
    assert p.n_days == n and p.start == datetime(2015, 1, 1, tzinfo=UTC) and p.name == "series"
    # centred 81-day mean, window truncated at the ends
    assert p.f107a_sfu[60] == pytest.approx(np.mean(np.round(f, 3)[20:101]))
    assert p.f107a_sfu[0] == pytest.approx(np.mean(np.round(f, 3)[0:41]))
    assert np.all(p.kp == pytest.approx(3.0))
    assert p.provenance()["f107"]["observed"] == n


def test_from_csv_reports_bad_row(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("date,f107_sfu,ap\n2015-01-01,120,15\n2015-01-02,abc,15\n")
    with pytest.raises(InputError, match=r"f107_sfu = 'abc' on 2015-01-02"):
        from_csv(path)
    with pytest.raises(InputError, match="cannot be read"):
        from_csv(tmp_path / "missing.csv")


def test_from_json_3h_and_flags(tmp_path):
    days = [{"date": f"2016-02-{d:02d}", "f107_sfu": 90.0, "f107a_sfu": 95.0,
             "ap_3h": [0, 2, 3, 4, 5, 6, 7, 9], "f107_flag": "predicted"} for d in range(1, 6)]
    obj = {"name": "forecast", "source": "ops", "days": days}
    p = from_json(obj)
    assert p.name == "forecast" and p.source == "ops"
    np.testing.assert_allclose(p.kp[0], np.arange(8) / 3.0)
    assert np.all(p.f107_flag == ValueFlag.PREDICTED) and np.all(p.ap_flag == ValueFlag.OBSERVED)
    path = tmp_path / "f.json"
    path.write_text(json.dumps(days))
    q = from_json(path)
    np.testing.assert_array_equal(q.ap, p.ap)
    path.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        from_json(path)


# --- CelesTrak (spaceweather package data, no network) ---------------------------------------------


def test_celestrak_halloween_storms_2003():
    # Published planetary indices (GFZ Potsdam / NOAA SWPC): daily Ap 204 on 2003-10-29 and 191 on
    # 2003-10-30, Kp reaching 9o on both days; F10.7 on 2003-11-04 (X28 flare day) is burst-contaminated.
    p = from_celestrak(date(2003, 10, 28), 9)
    assert p.start == datetime(2003, 10, 28, tzinfo=UTC) and p.n_days == 9
    assert round(p.ap_daily_mean[1]) == 204
    assert round(p.ap_daily_mean[2]) == 191
    assert p.kp[1].max() == pytest.approx(9.0) and p.kp[2].max() == pytest.approx(9.0)
    assert p.ap[1].max() == 400.0
    assert np.all(p.ap_flag == ValueFlag.OBSERVED)
    assert 250.0 < p.f107_sfu[0] < 300.0  # solar maximum-like flux during the storm
    # the 560.9 sfu burst on 2003-11-04 is outside the MSIS range: interpolated between neighbours
    assert p.f107_flag[7] == ValueFlag.INTERPOLATED
    assert p.f107_sfu[7] == pytest.approx(0.5 * (p.f107_sfu[6] + p.f107_sfu[8]))
    assert np.sum(p.f107_flag == ValueFlag.OBSERVED) == 8
    prov = p.provenance()
    assert "CelesTrak" in prov["source"] and prov["f107"]["interpolated"] == 1


def test_celestrak_future_is_predicted():
    p = from_celestrak(date(2035, 1, 1), 60)
    assert np.all(p.f107_flag == ValueFlag.PREDICTED)
    # monthly predictions carry no geomagnetic index: Ap 15 filled in, flagged SYNTHETIC
    assert np.all(p.ap_flag == ValueFlag.SYNTHETIC) and np.all(p.ap == 15.0)
    assert np.all(np.isfinite(p.f107_sfu)) and 50.0 <= p.f107_sfu.min()
    # smooth between monthly values: no day-to-day jumps larger than a monthly change
    assert np.max(np.abs(np.diff(p.f107_sfu))) < 2.0
    assert "SYNTHETIC" in p.source
    assert from_celestrak(date(2035, 1, 1), 10, predicted_ap=7.0).ap[0, 0] == 7.0


def test_celestrak_out_of_range_names_available_range():
    first, last = celestrak_coverage()
    assert first == date(1957, 10, 1) and last.year >= 2040
    with pytest.raises(InputError, match=r"cover 1957-10-01\.\.\d{4}-\d\d-\d\d but the request .*1950-01-01"):
        from_celestrak(date(1950, 1, 1), 10)
    with pytest.raises(InputError, match=r"cover 1957-10-01\.\."):
        from_celestrak(last, 2)


def test_celestrak_never_downloads(monkeypatch):
    import requests

    import models.spaceweather as swm

    def no_network(*args, **kwargs):
        raise AssertionError("network access attempted")

    monkeypatch.setattr(requests, "get", no_network)
    swm._celestrak_table.cache_clear()
    p = from_celestrak(date(2001, 1, 1), 3)
    assert np.all(p.f107_flag == ValueFlag.OBSERVED)
