"""Tests of models.solar_inputs: the SWPC product parsers on files in the published layouts
(tests/data/swpc, written by tests/data/make_fixtures.py), a user CelesTrak file in both CelesTrak
formats, data age, and the one profile syntax.

Outside references: the product layouts (NOAA SWPC 27DO "27-day Space Weather Outlook Table", the
USAF/SWPC 45DF "45-Day AP and F10.7cm Flux Forecast", SWPC predicted-solar-cycle.json fields
time-tag / predicted_f10.7 / high_f10.7 / low_f10.7), CelesTrak's SpaceWx format description
(SW-All.csv columns, F10.7_DATA_TYPE OBS/INT/PRD/PRM, Kp x 10), the Bartels Kp <-> ap table, and
the NOAA record of the 2003 Halloween storms (Ap 204 on 2003-10-29, 3-hourly ap 400).
"""

from __future__ import annotations

import json
import shutil
from datetime import UTC, date, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest

from models import solar_inputs as si
from models import spaceweather as swx
from models.errors import InputError
from models.spaceweather import ValueFlag

DATA = Path(__file__).resolve().parents[1] / "data"
OUTLOOK = DATA / "swpc" / "27-day-outlook.txt"
FORECAST45 = DATA / "swpc" / "45-day-ap-forecast.txt"
CYCLE = DATA / "swpc" / "predicted-solar-cycle.json"
CSV_FILE = DATA / "celestrak" / "SW-All-2026-12.csv"
PRED = int(ValueFlag.PREDICTED)


def _edit(tmp_path: Path, src: Path, old: str, new: str) -> Path:
    text = src.read_text()
    assert old in text
    out = tmp_path / src.name
    out.write_text(text.replace(old, new, 1))
    return out


def _line_of(path: Path, needle: str) -> int:
    return next(k for k, ln in enumerate(path.read_text().splitlines(), start=1) if needle in ln)


# --- 27-day outlook ----------------------------------------------------------------------------------


def test_27day_outlook_values_flags_and_provenance():
    p = si.parse_swpc_27day(OUTLOOK)
    assert p.start == datetime(2026, 12, 21, tzinfo=UTC) and p.n_days == 27
    # rows of the file: "2026 Dec 21     167          15          4", "2027 Jan 01     133          12          3"
    assert p.f107_sfu[0] == 167.0 and p.f107_sfu[11] == 133.0 and p.date_of(11) == date(2027, 1, 1)
    np.testing.assert_array_equal(p.ap[0], np.full(8, 15.0))  # daily A index in all eight slots
    assert p.kp[11, 0] == pytest.approx(8.0 / 3.0)  # Ap 12 <-> Kp 3- (Bartels table)
    assert np.all(p.f107_flag == PRED) and np.all(p.ap_flag == PRED)
    # F10.7a: centred 81-day mean truncated to the days available -> every day the mean of all 27
    np.testing.assert_allclose(p.f107a_sfu, np.full(27, p.f107_sfu.mean()))
    prov = p.provenance()
    assert prov["issued"] == "2026-12-21T01:30:00+00:00"
    assert "27-day-outlook.txt" in prov["source"] and "issued 2026-12-21" in prov["source"]


@pytest.mark.parametrize(("old", "new", "match"), [
    ("2026 Dec 23     159", "2026 Dec 23     15O", r"line 14: 10\.7 cm radio flux = '15O' is not a number"),
    ("2026 Dec 23     159", "2026 Dec 23     -1 ", r"line 14: 10\.7 cm radio flux = -1 is outside .*missing"),
    ("2026 Dec 24     166           8          3", "2026 Dec 24     166           8          12",
     r"line 15: largest Kp index = 12 is outside the allowed range 0\.\.9"),
    ("2026 Dec 25", "2026 Dec 26", r"line 16: date 2026-12-26 does not follow 2026-12-24"),
    ("2026 Dec 25     160          12          3", "2026 Dec 25     160          12",
     r"line 16: .* is not a row"),
    (":Issued: 2026 Dec 21 0130 UTC", ":Issued: 2026 Dec 21", r"line 2: .* is not ':Issued:"),
])
def test_27day_outlook_malformed_names_the_line(tmp_path, old, new, match):
    with pytest.raises(InputError, match=match):
        si.parse_swpc_27day(_edit(tmp_path, OUTLOOK, old, new))


def test_27day_outlook_requires_issue_line(tmp_path):
    bad = _edit(tmp_path, OUTLOOK, ":Issued: 2026 Dec 21 0130 UTC\n", "")
    with pytest.raises(InputError, match="no ':Issued:"):
        si.parse_swpc_27day(bad)


# --- 45-day forecast ---------------------------------------------------------------------------------


def test_45day_forecast_values_and_flags():
    p = si.parse_swpc_45day(FORECAST45)
    assert p.start == datetime(2026, 12, 21, tzinfo=UTC) and p.n_days == 45
    assert p.date_of(44) == date(2027, 2, 3)
    # "21Dec26 012 22Dec26 025" (Ap) and "21Dec26 166 ... 03Feb27 126" (F10.7)
    assert p.ap[0, 0] == 12.0 and p.ap[1, 7] == 25.0
    assert p.f107_sfu[0] == 166.0 and p.f107_sfu[44] == 126.0
    assert np.all(p.f107_flag == PRED) and np.all(p.ap_flag == PRED)
    # centred 81-day mean truncated: day 0 averages days 0..40, day 44 days 4..44
    assert p.f107a_sfu[0] == pytest.approx(p.f107_sfu[:41].mean())
    assert p.f107a_sfu[44] == pytest.approx(p.f107_sfu[4:].mean())
    assert p.issued == datetime(2026, 12, 20, 21, 5, tzinfo=UTC)
    assert "45-day-ap-forecast.txt issued 2026-12-20" in p.source


def test_45day_forecast_malformed(tmp_path):
    line = _line_of(FORECAST45, "26Dec26 008")
    with pytest.raises(InputError, match=rf"line {line}: date '26Dex26' is not DDMonYY"):
        si.parse_swpc_45day(_edit(tmp_path, FORECAST45, "26Dec26 008", "26Dex26 008"))
    with pytest.raises(InputError, match=rf"line {line}: Ap = 4OO is not a number|Ap = '4OO' is not a number"):
        si.parse_swpc_45day(_edit(tmp_path, FORECAST45, "26Dec26 008", "26Dec26 4OO"))
    # an F10.7 block naming other days than the Ap block
    with pytest.raises(InputError, match="must name the same days"):
        si.parse_swpc_45day(_edit(tmp_path, FORECAST45, "21Dec26 166", "20Dec26 166"))
    with pytest.raises(InputError, match="no '45-DAY F10.7 CM FLUX FORECAST' block"):
        text = FORECAST45.read_text().split("45-DAY F10.7 CM FLUX FORECAST")[0]
        (tmp_path / "only-ap.txt").write_text(text)
        si.parse_swpc_45day(tmp_path / "only-ap.txt")


# --- predicted solar cycle (monthly) -----------------------------------------------------------------


def test_solar_cycle_monthly_interpolation():
    recs = json.loads(CYCLE.read_text())
    p = si.parse_swpc_solar_cycle(CYCLE)
    assert p.start == datetime(2026, 12, 1, tzinfo=UTC)
    assert p.end == datetime(2031, 1, 1, tzinfo=UTC)  # last month 2030-12 included
    # December has 31 days: its middle is day 15 (Dec 16 00:00 .. 24:00 centred at 16.0 -> index 15)
    assert p.f107_sfu[15] == pytest.approx(recs[0]["predicted_f10.7"])
    # January 2027 (31 days) likewise at Jan 16 (index 46); between the two middles, linear in time:
    dec, jan = recs[0]["predicted_f10.7"], recs[1]["predicted_f10.7"]
    assert p.f107_sfu[46] == pytest.approx(jan)
    assert p.f107_sfu[30] == pytest.approx(dec + (jan - dec) * (30 - 15) / (46 - 15))  # 31 December
    # held flat before the first middle
    assert p.f107_sfu[0] == pytest.approx(dec)
    assert np.all(p.f107_flag == PRED)
    assert np.all(p.ap_flag == int(ValueFlag.SYNTHETIC)) and np.all(p.ap == 15.0)
    hi = si.parse_swpc_solar_cycle(CYCLE, series="high")
    assert hi.f107_sfu[15] == pytest.approx(recs[0]["high_f10.7"])
    assert "issue date not stated" in p.source
    stated = si.parse_swpc_solar_cycle(CYCLE, issued=datetime(2026, 12, 1, tzinfo=UTC))
    assert stated.provenance()["issued"].startswith("2026-12-01")


def test_solar_cycle_malformed(tmp_path):
    recs = json.loads(CYCLE.read_text())
    bad = [dict(r) for r in recs]
    bad[3]["predicted_f10.7"] = -1
    (tmp_path / "a.json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match=r"record 3 .*time-tag 2027-03: predicted_f10\.7 = -1\.0 is outside"):
        si.parse_swpc_solar_cycle(tmp_path / "a.json")
    gap = recs[:2] + recs[3:]
    (tmp_path / "b.json").write_text(json.dumps(gap))
    with pytest.raises(InputError, match="record 2 .* does not follow 2027-01"):
        si.parse_swpc_solar_cycle(tmp_path / "b.json")
    (tmp_path / "c.json").write_text('[{"time-tag": "2026-12",\n "predicted_f10.7": }]')
    with pytest.raises(InputError, match="line 2: not valid JSON"):
        si.parse_swpc_solar_cycle(tmp_path / "c.json")
    with pytest.raises(InputError, match="series = 'mean' is not one of predicted, high, low"):
        si.parse_swpc_solar_cycle(CYCLE, series="mean")


def test_detect_file_kind_by_content(tmp_path):
    for src, kind in ((OUTLOOK, "swpc-27day"), (FORECAST45, "swpc-45day"), (CYCLE, "swpc-cycle"),
                      (CSV_FILE, "celestrak")):
        renamed = tmp_path / f"download-{kind}.dat"  # the name does not matter
        shutil.copy(src, renamed)
        assert si.detect_file_kind(renamed) == kind
    (tmp_path / "x.bin").write_text("hello")
    with pytest.raises(InputError, match="not a recognised solar-input file"):
        si.detect_file_kind(tmp_path / "x.bin")


# --- a user CelesTrak file ---------------------------------------------------------------------------


def test_celestrak_csv_reads_as_the_text_format():
    """June 2026 rows of the CSV fixture are the bundled text file's rows in CelesTrak's CSV format."""
    a = swx.from_celestrak(date(2026, 6, 1), 30, path=CSV_FILE)
    b = swx.from_celestrak(date(2026, 6, 1), 30)
    np.testing.assert_array_equal(a.f107_sfu, b.f107_sfu)
    np.testing.assert_array_equal(a.ap, b.ap)
    np.testing.assert_allclose(a.kp, b.kp, atol=1e-12)  # Kp x 10 in both formats
    np.testing.assert_array_equal(a.f107_flag, b.f107_flag)
    assert "SW-All-2026-12.csv" in a.source


def test_celestrak_csv_flags_by_data_type():
    first, last = swx.celestrak_coverage(CSV_FILE)
    assert first == date(2026, 6, 1) and last == date(2027, 12, 1)
    p = swx.from_celestrak(date(2026, 12, 10), 60, path=CSV_FILE)
    # OBS to 2026-12-16, PRD (45-day) 2026-12-17 .. 2027-01-30, PRM monthly after
    assert np.all(p.f107_flag[:7] == int(ValueFlag.OBSERVED)) and np.all(p.f107_flag[7:] == PRED)
    assert np.all(p.ap_flag[:7] == int(ValueFlag.OBSERVED)) and np.all(p.ap_flag[7:52] == PRED)
    assert np.all(p.ap_flag[52:] == int(ValueFlag.SYNTHETIC))  # PRM rows carry no Ap
    # F10.7a is the file's F10.7_OBS_CENTER81 column on the observed days
    rows = {ln.split(",")[0]: ln.split(",") for ln in CSV_FILE.read_text().splitlines()[1:]}
    assert p.f107a_sfu[0] == float(rows["2026-12-10"][27])
    # the bundled file (updated 2026-07-01) has only predictions on those days
    old = swx.from_celestrak(date(2026, 12, 10), 60)
    assert np.all(old.f107_flag == PRED)


def test_celestrak_text_file_given_by_path_matches_bundled():
    import spaceweather as sw

    a = swx.from_celestrak(date(2022, 1, 1), 365, path=sw.SW_PATH_5Y)
    b = swx.from_celestrak(date(2022, 1, 1), 365)
    for f in ("f107_sfu", "f107a_sfu", "ap", "kp", "f107_flag", "ap_flag"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert a.issued == datetime(2026, 7, 1, 8, 32, 18, tzinfo=UTC)  # its UPDATED line


@pytest.mark.parametrize(("old", "new", "match"), [
    ("2026-06-05,", "2026-06-5x,", "line 6: DATE = '2026-06-5x' is not YYYY-MM-DD"),
    (",OBS,", ",OBX,", "line 2: F10.7_DATA_TYPE = 'OBX' is not one of OBS, INT, PRD, PRM"),
    ("2026-06-03,2629,18,", "2026-06-03,2629,18,,", "line 4: 32 fields, the header has 31"),
    ("F10.7_OBS_CENTER81,", "F10.7_OBS_CTR81,", "line 1: header lacks .*F10.7_OBS_CENTER81"),
])
def test_celestrak_csv_malformed(tmp_path, old, new, match):
    with pytest.raises(InputError, match=match):
        swx.from_celestrak(date(2026, 6, 1), 10, path=_edit(tmp_path, CSV_FILE, old, new))


def test_celestrak_file_coverage_error():
    with pytest.raises(InputError, match=r"CelesTrak file SW-All-2026-12.csv cover 2026-06-01\.\.2027-12-01"):
        swx.from_celestrak(date(2026, 1, 1), 10, path=CSV_FILE)


# --- data age ----------------------------------------------------------------------------------------


def test_bundled_data_age_after_its_date():
    age = si.celestrak_age(datetime(2026, 12, 18, 6, tzinfo=UTC), 60)
    assert age.file_date == date(2026, 7, 1) and age.last_observed == date(2026, 6, 30)
    assert age.days_after_file == 170
    assert age.counts["f107"]["predicted"] == 61 and age.first_predicted_day == 0  # 06:00 + 60 d -> 61 days
    assert "dated 2026-07-01, 170 days before the epoch 2026-12-18" in age.message
    d = age.to_dict()
    assert d["file_date"] == "2026-07-01" and d["counts"]["f107"]["observed"] == 0


def test_data_age_observed_then_predicted():
    age = si.celestrak_age(date(2026, 6, 1), 60)
    assert age.counts["f107"]["observed"] == 30 and age.first_predicted_day == 30
    newer = si.celestrak_age(date(2026, 12, 1), 10, path=CSV_FILE)
    assert newer.file_date == date(2026, 12, 17) and newer.counts["f107"]["observed"] == 10
    swpc = si.data_age(si.parse_swpc_27day(OUTLOOK), date(2026, 12, 23), 5)
    assert swpc.file_date == date(2026, 12, 21) and swpc.days_after_file == 2
    with pytest.raises(InputError, match="covers 2026-12-21..2027-01-16"):
        si.data_age(si.parse_swpc_27day(OUTLOOK), date(2027, 1, 10), 30)


# --- the one syntax ----------------------------------------------------------------------------------

E2026 = datetime(2026, 3, 1, tzinfo=UTC)


def test_spec_preset_and_shift():
    p = si.solar_profile_from_spec("moderate", epoch=E2026, days=30)
    ref = swx.preset("moderate", start=E2026, days=30)
    np.testing.assert_array_equal(p.f107_sfu, ref.f107_sfu)
    s = si.solar_profile_from_spec("moderate@shift=9", epoch=E2026, days=30)
    assert s.start == E2026
    # the series 9 days ahead: day d of the shifted profile is day d + 9 of the preset begun 9 days earlier
    longer = swx.preset("moderate", start=E2026 - timedelta(days=9), days=39)
    np.testing.assert_array_equal(s.f107_sfu, longer.f107_sfu[9:])
    assert si.solar_profile_from_spec("critical").n_days == 366


def test_spec_year_follows_year_and_replays():
    y = si.solar_profile_from_spec("2003")
    assert y.start == datetime(2003, 1, 1, tzinfo=UTC) and y.n_days == 365
    np.testing.assert_array_equal(y.f107_sfu, swx.from_celestrak(date(2003, 1, 1), 365).f107_sfu)
    leap = si.solar_profile_from_spec("2016")
    assert leap.n_days == 366
    inside = si.solar_profile_from_spec("2003", epoch=datetime(2003, 3, 1, 12, tzinfo=UTC), days=10)
    assert inside.start == datetime(2003, 3, 1, tzinfo=UTC) and inside.n_days == 11
    # a forecast year other than the truth year: 2015's values dated from the 2016 epoch
    fc = si.solar_profile_from_spec("2015", epoch=datetime(2016, 1, 1, tzinfo=UTC), days=60)
    assert fc.start == datetime(2016, 1, 1, tzinfo=UTC) and "replayed" in fc.name
    np.testing.assert_array_equal(fc.f107_sfu, swx.from_celestrak(date(2015, 1, 1), 60).f107_sfu)
    sh = si.solar_profile_from_spec("2015@shift=9", epoch=datetime(2016, 1, 1, tzinfo=UTC), days=60)
    np.testing.assert_array_equal(sh.f107_sfu, swx.from_celestrak(date(2015, 1, 10), 60).f107_sfu)


def test_spec_range_is_inclusive_halloween_2003():
    p = si.solar_profile_from_spec("2003-10-28..2003-11-05")
    assert p.start == datetime(2003, 10, 28, tzinfo=UTC) and p.n_days == 9
    # NOAA: Ap 204 on 2003-10-29; 3-hourly ap reached 400 on 29-30 October
    assert p.ap_daily_mean[1] == pytest.approx(204.0, abs=1.0)
    assert p.ap.max() == 400.0
    with pytest.raises(InputError, match="ends before the request needs"):
        si.solar_profile_from_spec("2003-10-28..2003-11-05", epoch=date(2003, 11, 1), days=10)


def test_spec_files_and_modifiers(tmp_path):
    p = si.solar_profile_from_spec(str(OUTLOOK), epoch=datetime(2026, 12, 25, tzinfo=UTC), days=5)
    assert p.start == datetime(2026, 12, 25, tzinfo=UTC) and p.n_days == 5
    assert p.f107_sfu[0] == 160.0 and p.issued is not None  # "2026 Dec 25     160"
    whole = si.solar_profile_from_spec(str(FORECAST45))
    assert whole.n_days == 45
    with pytest.raises(InputError, match="covers 2026-12-21..2027-01-16 but the request needs 2026-12-01"):
        si.solar_profile_from_spec(str(OUTLOOK), epoch=date(2026, 12, 1), days=5)
    scaled = si.solar_profile_from_spec(f"{FORECAST45}@scale=0.85")
    np.testing.assert_allclose(scaled.f107_sfu, 0.85 * whole.f107_sfu)
    assert np.all(scaled.f107_flag == int(ValueFlag.SYNTHETIC))
    # the day-series CSV that `budget --profile` already accepts (models.spaceweather.from_csv columns)
    (tmp_path / "flux.csv").write_text("date,f107_sfu,ap\n2026-03-01,120,7\n2026-03-02,125,9\n2026-03-03,130,12\n")
    u = si.solar_profile_from_spec(str(tmp_path / "flux.csv"), epoch=E2026, days=2)
    np.testing.assert_array_equal(u.f107_sfu, [120.0, 125.0])
    c = si.solar_profile_from_spec(str(CSV_FILE), epoch=date(2026, 12, 1), days=20)
    assert c.start.date() == date(2026, 12, 1) and c.f107_flag[0] == int(ValueFlag.OBSERVED)


@pytest.mark.parametrize(("spec", "match"), [
    ("moderat", "'moderat' is not recognised; allowed: a preset"),
    ("nope.csv", "file 'nope.csv' does not exist"),
    ("moderate@shift=x", "profile shift: 'x' is not an integer"),
    ("moderate@scale=-1", "profile scale: -1 must be a finite number > 0"),
    ("moderate@phase=3", "modifier '@phase=3' is not one of @shift=N, @scale=k"),
    ("2003-02-30..2003-03-01", "a range is YYYY-MM-DD..YYYY-MM-DD"),
    ("1950", "CelesTrak data cover 1957-10-01"),
])
def test_spec_errors(spec, match):
    with pytest.raises(InputError, match=match):
        si.solar_profile_from_spec(spec)


def test_splice_short_term_then_monthly():
    """45-day forecast, then the monthly prediction: the operators' usual year-long input."""
    spec = f"{FORECAST45}+{CYCLE}"
    p = si.solar_profile_from_spec(spec, epoch=datetime(2026, 12, 21, tzinfo=UTC), days=365)
    f45, cyc = si.parse_swpc_45day(FORECAST45), si.parse_swpc_solar_cycle(CYCLE)
    assert p.start == datetime(2026, 12, 21, tzinfo=UTC) and p.n_days == 365
    np.testing.assert_array_equal(p.f107_sfu[:45], f45.f107_sfu)  # the first covering profile wins
    k = (date(2027, 2, 4) - date(2026, 12, 1)).days  # the day after the 45-day file
    np.testing.assert_array_equal(p.f107_sfu[45:], cyc.f107_sfu[k:k + 320])
    assert np.all(p.ap_flag[:45] == PRED) and np.all(p.ap_flag[45:] == int(ValueFlag.SYNTHETIC))
    # F10.7a of the spliced series: day 30's centred 81-day window reaches into the monthly part
    assert p.f107a_sfu[30] == pytest.approx(p.f107_sfu[0:71].mean())
    assert "2026-12-21..2027-02-03 from [NOAA SWPC 45-day" in p.source
    with pytest.raises(InputError, match="no profile covers 2027-01-17"):
        si.splice([si.parse_swpc_27day(OUTLOOK), si.parse_swpc_45day(FORECAST45).slice_days(30, 15)])
