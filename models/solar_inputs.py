"""Solar inputs as operators have them, and the one profile syntax every command accepts.

Parsers (each returns a :class:`models.spaceweather.SolarProfile` flagged PREDICTED, ``issued`` set to the
product's issue time, ``source`` naming the file and the issue date):

* NOAA SWPC 27-day outlook (``27-day-outlook.txt``, product 27DO): after the ``:Product:`` /
  ``:Issued: 2026 Dec 21 0130 UTC`` header and ``#`` comments, one row per day
  ``2026 Dec 21     150          12          3`` = UTC date, 10.7 cm radio flux (sfu), planetary A
  index, largest Kp index. The daily A index fills the eight 3-hourly ap slots (Kp from the Bartels
  table); the *largest* Kp is a daily maximum, not a 3-hourly value, and is only checked (0..9).
* NOAA SWPC / USAF 45-day forecast (``45-day-ap-forecast.txt``, product 45DF): a ``45-DAY AP
  FORECAST`` block and a ``45-DAY F10.7 CM FLUX FORECAST`` block of ``21Dec26 012`` (DDMonYY value)
  pairs, five to a line, then ``FORECASTER: ...`` and ``99999``. The blocks must name the same days.
* NOAA SWPC predicted solar cycle (``predicted-solar-cycle.json``): a JSON list of monthly records
  ``{"time-tag": "2026-12", "predicted_ssn", "high_ssn", "low_ssn", "predicted_f10.7", "high_f10.7",
  "low_f10.7"}``. The chosen series (predicted / high / low F10.7) is put at the middle of each month
  and linearly interpolated per day (held flat before the first and after the last mid-month), as
  the CelesTrak monthly predictions are; no geomagnetic index is published: ap = 15 (Kp 3o) flagged
  SYNTHETIC, as :func:`models.spaceweather.from_celestrak` does. The file carries no issue date: pass
  ``issued`` if known.

F10.7a is handled as :func:`models.spaceweather.from_records` does for any user series: the centred
81-day mean of the file's own daily values, truncated at the ends (a 27-day file's F10.7a is thus
the mean of the days it has). Malformed input raises :class:`models.errors.InputError` naming the
file and line (or record).

:func:`solar_profile_from_spec` parses the one syntax of ``--profile`` / ``--forecast`` (see there);
:func:`data_age` says how old the data behind a profile are for a given epoch.

Size (~720 lines): three published file formats, each parser with its format described beside it, and the
syntax that combines them; splitting would separate each parser from the syntax that dispatches to it.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, date, datetime, timedelta
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from models import spaceweather as swx
from models.constants import SECONDS_PER_DAY
from models.errors import InputError
from models.spaceweather import (
    PRESET_AP,
    PRESET_NAMES,
    SLOTS_PER_DAY,
    SolarProfile,
    ValueFlag,
    centred_mean,
    kp_from_ap,
)

_MONTHS = {m: k for k, m in enumerate(("JAN", "FEB", "MAR", "APR", "MAY", "JUN", "JUL", "AUG", "SEP", "OCT",
                                       "NOV", "DEC"), start=1)}
_ISSUED_RE = re.compile(r"^:Issued:\s*(\d{4})\s+([A-Za-z]{3})\s+(\d{1,2})\s+(\d{4})\s*UTC\s*$")


# --- small helpers -----------------------------------------------------------------------------------


def _read_text(path: str | Path) -> tuple[Path, str]:
    p = Path(path)
    try:
        return p, p.read_text(encoding="utf-8-sig", errors="strict")
    except OSError as exc:
        raise InputError(f"path = {str(p)!r} cannot be read: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise InputError(f"path = {str(p)!r} is not a text file ({exc.reason} at byte {exc.start})") from exc


def _issued(lines: list[str], name: str) -> datetime:
    for no, ln in enumerate(lines, start=1):
        if ln.startswith(":Issued:"):
            m = _ISSUED_RE.match(ln.strip())
            mon = _MONTHS.get(m.group(2).upper()) if m else None
            if m is None or mon is None:
                raise InputError(f"{name} line {no}: {ln.strip()!r} is not ':Issued: YYYY Mon DD HHMM UTC'")
            hhmm = m.group(4)
            try:
                return datetime(int(m.group(1)), mon, int(m.group(3)), int(hhmm[:2]), int(hhmm[2:]), tzinfo=UTC)
            except ValueError as exc:
                raise InputError(f"{name} line {no}: {ln.strip()!r}: {exc}") from exc
    raise InputError(f"{name}: no ':Issued: YYYY Mon DD HHMM UTC' line (an SWPC product states its issue time)")


def _number(text: str, field: str, lo: float, hi: float, where: str, unit: str = "") -> float:
    try:
        v = float(text)
    except ValueError as exc:
        raise InputError(f"{where}: {field} = {text!r} is not a number") from exc
    if not (math.isfinite(v) and lo <= v <= hi):
        u = f" {unit}" if unit else ""
        missing = " (-1 marks a missing value in SWPC products)" if v == -1 else ""
        raise InputError(f"{where}: {field} = {text} is outside the allowed range {lo:g}..{hi:g}{u}{missing}")
    return v


def _daily_profile(name: str, days: list[date], f107: list[float], ap_daily: list[float], source: str,
                   issued: datetime | None) -> SolarProfile:
    start = datetime(days[0].year, days[0].month, days[0].day, tzinfo=UTC)
    f = np.array(f107, dtype=np.float64)
    ap = np.repeat(np.array(ap_daily, dtype=np.float64)[:, None], SLOTS_PER_DAY, axis=1)
    flags = np.full(len(days), int(ValueFlag.PREDICTED), np.int8)
    return SolarProfile(name=name, start=start, f107_sfu=f, f107a_sfu=centred_mean(f), ap=ap, kp=kp_from_ap(ap),
                        f107_flag=flags, ap_flag=flags.copy(), source=source, issued=issued)


def _check_consecutive(days: list[date], where: list[str]) -> None:
    for k in range(1, len(days)):
        if days[k] != days[k - 1] + timedelta(days=1):
            raise InputError(f"{where[k]}: date {days[k].isoformat()} does not follow {days[k - 1].isoformat()} "
                             "(the days must be consecutive)")


# --- NOAA SWPC 27-day outlook ------------------------------------------------------------------------

_ROW27_RE = re.compile(r"^\s*(\d{4})\s+([A-Za-z]{3})\s+(\d{1,2})\s+(\S+)\s+(\S+)\s+(\S+)\s*$")


def parse_swpc_27day(path: str | Path) -> SolarProfile:
    """NOAA SWPC 27-day Space Weather Outlook Table (``27-day-outlook.txt``) -> PREDICTED profile."""
    p, text = _read_text(path)
    lines = text.splitlines()
    issued = _issued(lines, p.name)
    days: list[date] = []
    f107: list[float] = []
    ap: list[float] = []
    where: list[str] = []
    for no, ln in enumerate(lines, start=1):
        s = ln.strip()
        if not s or s.startswith((":", "#")):
            continue
        w = f"{p.name} line {no}"
        m = _ROW27_RE.match(ln)
        mon = _MONTHS.get(m.group(2).upper()) if m else None
        if m is None or mon is None:
            raise InputError(f"{w}: {s!r} is not a row 'YYYY Mon DD  flux  A-index  largest-Kp'")
        try:
            d = date(int(m.group(1)), mon, int(m.group(3)))
        except ValueError as exc:
            raise InputError(f"{w}: {s!r}: {exc}") from exc
        f107.append(_number(m.group(4), "10.7 cm radio flux", *swx.F107_RANGE_SFU, w, "sfu"))
        ap.append(_number(m.group(5), "planetary A index", *swx.AP_RANGE, w))
        _number(m.group(6), "largest Kp index", *swx.KP_RANGE, w)
        days.append(d)
        where.append(w)
    if not days:
        raise InputError(f"{p.name}: no outlook rows 'YYYY Mon DD  flux  A-index  largest-Kp'")
    _check_consecutive(days, where)
    iss = issued.strftime("%Y-%m-%d %H:%M UTC")
    source = (f"NOAA SWPC 27-day outlook {p.name} issued {iss}: daily 10.7 cm flux and planetary A index "
              "(in all 8 ap slots, Kp from the table); F10.7a = centred 81-day mean of the file's days")
    return _daily_profile(f"swpc-27day {issued.date().isoformat()}", days, f107, ap, source, issued)


# --- NOAA SWPC / USAF 45-day forecast ----------------------------------------------------------------

_AP45 = "45-DAY AP FORECAST"
_F45 = "45-DAY F10.7 CM FLUX FORECAST"
_TOKEN45_RE = re.compile(r"^(\d{2})([A-Za-z]{3})(\d{2})$")


def _parse_pairs(tokens: list[str], w: str) -> list[tuple[date, str]]:
    if len(tokens) % 2:
        raise InputError(f"{w}: {' '.join(tokens)!r} is not a sequence of 'DDMonYY value' pairs")
    out = []
    for k in range(0, len(tokens), 2):
        m = _TOKEN45_RE.match(tokens[k])
        mon = _MONTHS.get(m.group(2).upper()) if m else None
        if m is None or mon is None:
            raise InputError(f"{w}: date {tokens[k]!r} is not DDMonYY (e.g. 21Dec26)")
        try:
            d = date(2000 + int(m.group(3)), mon, int(m.group(1)))
        except ValueError as exc:
            raise InputError(f"{w}: date {tokens[k]!r}: {exc}") from exc
        out.append((d, tokens[k + 1]))
    return out


def parse_swpc_45day(path: str | Path) -> SolarProfile:
    """45-day Ap and F10.7 cm flux forecast (``45-day-ap-forecast.txt``) -> PREDICTED profile."""
    p, text = _read_text(path)
    lines = text.splitlines()
    issued = _issued(lines, p.name)
    blocks: dict[str, list[tuple[date, str, str]]] = {_AP45: [], _F45: []}
    current: str | None = None
    for no, ln in enumerate(lines, start=1):
        s = ln.strip()
        if not s or s.startswith((":", "#")):
            continue
        if s in blocks:
            current = s
            continue
        if s.startswith("FORECASTER") or s == "99999":
            current = None
            continue
        w = f"{p.name} line {no}"
        if current is None:
            raise InputError(f"{w}: {s!r} is outside the '{_AP45}' and '{_F45}' blocks")
        blocks[current].extend((d, v, w) for d, v in _parse_pairs(s.split(), w))
    for title, rows in blocks.items():
        if not rows:
            raise InputError(f"{p.name}: no '{title}' block (or it is empty)")
    ap_rows, f_rows = blocks[_AP45], blocks[_F45]
    days = [d for d, _, _ in ap_rows]
    _check_consecutive(days, [w for _, _, w in ap_rows])
    f_days = [d for d, _, _ in f_rows]
    if f_days != days:
        k = next((k for k, (a, b) in enumerate(zip(days, f_days, strict=False)) if a != b), min(len(days), len(f_days)))
        w = f_rows[k][2] if k < len(f_rows) else f"{p.name} (end of the F10.7 block)"
        raise InputError(f"{w}: the F10.7 block names {len(f_days)} days ({f_days[0].isoformat()}..), the Ap "
                         f"block {len(days)} ({days[0].isoformat()}..); they must name the same days (differ at "
                         f"entry {k + 1})")
    ap = [_number(v, "Ap", *swx.AP_RANGE, w) for _, v, w in ap_rows]
    f107 = [_number(v, "F10.7", *swx.F107_RANGE_SFU, w, "sfu") for _, v, w in f_rows]
    iss = issued.strftime("%Y-%m-%d %H:%M UTC")
    source = (f"NOAA SWPC 45-day Ap and F10.7 forecast {p.name} issued {iss}: daily Ap (in all 8 ap slots, Kp "
              "from the table); F10.7a = centred 81-day mean of the file's days")
    return _daily_profile(f"swpc-45day {issued.date().isoformat()}", days, f107, ap, source, issued)


# --- NOAA SWPC predicted solar cycle (monthly) -------------------------------------------------------

SOLAR_CYCLE_SERIES = ("predicted", "high", "low")


def parse_swpc_solar_cycle(path: str | Path, series: str = "predicted", issued: datetime | None = None,
                           predicted_ap: float = PRESET_AP) -> SolarProfile:
    """NOAA SWPC ``predicted-solar-cycle.json`` (monthly) -> daily PREDICTED F10.7, SYNTHETIC ap.

    ``series``: ``predicted`` (``predicted_f10.7``), ``high`` or ``low`` (the expected range). Coverage:
    from the first day of the first month to the last day of the last month.
    """
    if series not in SOLAR_CYCLE_SERIES:
        raise InputError(f"series = {series!r} is not one of {', '.join(SOLAR_CYCLE_SERIES)}")
    _number(repr(float(predicted_ap)), "predicted_ap", *swx.AP_RANGE, "parse_swpc_solar_cycle")
    p, text = _read_text(path)
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{p.name} line {exc.lineno}: not valid JSON ({exc.msg})") from exc
    if not isinstance(obj, list) or not obj:
        raise InputError(f"{p.name}: must be a non-empty JSON list of monthly records "
                         "{'time-tag': 'YYYY-MM', 'predicted_f10.7': ...}")
    key = f"{series}_f10.7"
    months: list[date] = []
    vals: list[float] = []
    for k, rec in enumerate(obj):
        w = f"{p.name} record {k} (of {len(obj)})"
        if not isinstance(rec, Mapping):
            raise InputError(f"{w}: {rec!r} is not an object")
        tag = rec.get("time-tag")
        try:
            y, mo = str(tag).split("-")
            m0 = date(int(y), int(mo), 1)
        except ValueError as exc:
            raise InputError(f"{w}: time-tag = {tag!r} is not 'YYYY-MM'") from exc
        w = f"{w}, time-tag {tag}"
        if months and m0 != _next_month(months[-1]):
            raise InputError(f"{w}: does not follow {months[-1].strftime('%Y-%m')} (months must be consecutive)")
        v = rec.get(key)
        if v is None or isinstance(v, bool) or not isinstance(v, int | float):
            raise InputError(f"{w}: {key} = {v!r} must be a number")
        vals.append(_number(repr(float(v)), key, *swx.F107_RANGE_SFU, w, "sfu"))
        months.append(m0)
    first, end = months[0], _next_month(months[-1])
    n = (end - first).days
    mid = np.array([((m0 - first).days + (_next_month(m0) - m0).days / 2.0 - 0.5) for m0 in months])
    f = np.interp(np.arange(n, dtype=np.float64), mid, np.array(vals))
    ap = np.full((n, SLOTS_PER_DAY), float(predicted_ap))
    when = f"issued {issued.strftime('%Y-%m-%d')}" if issued else "issue date not stated in the file"
    source = (f"NOAA SWPC predicted solar cycle {p.name} ({when}), {key}: monthly values at mid-month, "
              f"linearly interpolated per day; F10.7a = centred 81-day mean; ap = {float(predicted_ap):g} "
              "(SYNTHETIC: no geomagnetic prediction)")
    return SolarProfile(name=f"swpc-cycle {series} {first.strftime('%Y-%m')}..{months[-1].strftime('%Y-%m')}",
                        start=datetime(first.year, first.month, 1, tzinfo=UTC), f107_sfu=f, f107a_sfu=centred_mean(f),
                        ap=ap, kp=kp_from_ap(ap), f107_flag=np.full(n, int(ValueFlag.PREDICTED), np.int8),
                        ap_flag=np.full(n, int(ValueFlag.SYNTHETIC), np.int8), source=source,
                        issued=issued.astimezone(UTC) if issued else None)


def _next_month(d: date) -> date:
    return date(d.year + d.month // 12, d.month % 12 + 1, 1)


# --- which file is it? -------------------------------------------------------------------------------

FILE_KINDS = ("swpc-27day", "swpc-45day", "swpc-cycle", "celestrak", "csv", "json")


def detect_file_kind(path: str | Path) -> str:
    """One of :data:`FILE_KINDS`, from the file's content (the name's suffix only separates csv / json)."""
    p = Path(path)
    try:
        head = p.read_bytes()[:8192].decode("utf-8", errors="replace").lstrip("\ufeff")
    except OSError as exc:
        raise InputError(f"path = {str(p)!r} cannot be read: {exc.strerror}") from exc
    if _AP45 in head or "45 Day AP" in head:
        return "swpc-45day"
    if "27-day Space Weather Outlook" in head or "27DO" in head:
        return "swpc-27day"
    if "CssiSpaceWeather" in head or head.lstrip().startswith("DATE,BSRN,ND,KP1") or "\nDATE,BSRN,ND,KP1" in head:
        return "celestrak"
    stripped = head.lstrip()
    if stripped.startswith("[") and '"time-tag"' in head and "f10.7" in head:
        return "swpc-cycle"
    if stripped.startswith(("[", "{")) or p.suffix.lower() == ".json":
        return "json"
    if p.suffix.lower() == ".csv":
        return "csv"
    raise InputError(f"{p.name}: not a recognised solar-input file (SWPC 27-day outlook, SWPC 45-day forecast, "
                     "SWPC predicted-solar-cycle JSON, CelesTrak SW-All CSV/text, or a .csv/.json day series)")


def profile_from_file(path: str | Path) -> SolarProfile:
    """Any supported solar-input file, detected by content (see :func:`detect_file_kind`)."""
    kind = detect_file_kind(path)
    if kind == "swpc-27day":
        return parse_swpc_27day(path)
    if kind == "swpc-45day":
        return parse_swpc_45day(path)
    if kind == "swpc-cycle":
        return parse_swpc_solar_cycle(path)
    if kind == "celestrak":
        first, last = swx.celestrak_coverage(path)
        prof = swx.from_celestrak(first, (last - first).days + 1, path=path)
        return prof.replace(name=f"celestrak file {Path(path).name}")
    if kind == "csv":
        return swx.from_csv(path)
    return swx.from_json(str(path))


# --- CelesTrak helpers: a year, a date range ---------------------------------------------------------


def _midnight(t: datetime | date) -> datetime:
    if isinstance(t, datetime):
        if t.utcoffset() is None:
            raise InputError(f"epoch = {t.isoformat()} must be timezone-aware (UTC)")
        t = t.astimezone(UTC)
        return datetime(t.year, t.month, t.day, tzinfo=UTC)
    return datetime(t.year, t.month, t.day, tzinfo=UTC)


def _span_days(epoch: datetime | date, days: float) -> int:
    """Whole days from epoch's midnight needed to cover [epoch, epoch + days]."""
    if not (isinstance(days, int | float) and math.isfinite(days) and days > 0):
        raise InputError(f"days = {days!r} must be a finite number > 0")
    frac = 0.0
    if isinstance(epoch, datetime):
        frac = (epoch.astimezone(UTC) - _midnight(epoch)).total_seconds() / SECONDS_PER_DAY
    return max(1, int(math.ceil(frac + days - 1e-9)))


def _relabel(prof: SolarProfile, start: datetime, note: str) -> SolarProfile:
    return prof.replace(start=start, name=f"{prof.name} {note}", source=f"{prof.source}; {note}")


def _same_day_in(year: int, d: date) -> date:
    try:
        return d.replace(year=year)
    except ValueError:  # 29 Feb into a common year
        return date(year, 2, 28)


def celestrak_range(first: date, last: date, *, epoch: datetime | date | None = None, days: float | None = None,
                    path: str | Path | None = None) -> SolarProfile:
    """CelesTrak days ``first .. last`` (inclusive, as the API's ``solar_profile`` start/end).

    With ``epoch`` inside the range the profile starts at the epoch's day (and covers ``days`` from it, or
    to ``last``); with ``epoch`` outside it the range is *replayed*: the same values dated from the
    epoch's day on (e.g. a forecast that differs from the truth), which the name and source say.
    """
    if last < first:
        raise InputError(f"range end = {last.isoformat()} comes before its start {first.isoformat()}")
    length = (last - first).days + 1
    if epoch is None:
        n = length if days is None else _span_days(first, days)
        if n > length:
            raise InputError(f"days = {days} exceeds the range {first.isoformat()}..{last.isoformat()} ({length} days)")
        prof = swx.from_celestrak(first, n, path=path)
        return prof.replace(name=f"celestrak {first.isoformat()}..{(first + timedelta(days=n - 1)).isoformat()}")
    e0 = _midnight(epoch)
    inside = first <= e0.date() <= last
    off = (e0.date() - first).days if inside else 0
    n = (length - off) if days is None else _span_days(epoch, days)
    if off + n > length:
        end = (first + timedelta(days=off + n - 1)).isoformat()
        raise InputError(f"the range {first.isoformat()}..{last.isoformat()} ends before the request needs "
                         f"({e0.date().isoformat()} + {n} days, to {end})")
    src_start = first + timedelta(days=off)
    prof = swx.from_celestrak(src_start, n, path=path)
    prof = prof.replace(name=f"celestrak {src_start.isoformat()}..{(src_start + timedelta(days=n - 1)).isoformat()}")
    if inside:
        return prof
    return _relabel(prof, e0, f"replayed from {e0.date().isoformat()}")


def celestrak_year(year: int, *, epoch: datetime | date | None = None, days: float | None = None,
                   path: str | Path | None = None) -> SolarProfile:
    """CelesTrak calendar year ``year``: from 1 January (or from the epoch's day when the epoch lies in
    that year) for ``days`` (default: to 31 December; the request may run past the year end if the
    data do). An epoch in another year replays the year's values from the same day of year
    (29 February -> 28 February), dated from the epoch: ``--forecast 2015`` against a 2016 truth."""
    if not isinstance(year, int) or not 1900 <= year <= 2100:
        raise InputError(f"year = {year!r} is outside the allowed range 1900..2100")
    jan1, dec31 = date(year, 1, 1), date(year, 12, 31)
    if epoch is None:
        n = (dec31 - jan1).days + 1 if days is None else _span_days(jan1, days)
        prof = swx.from_celestrak(jan1, n, path=path)
        return prof.replace(name=f"celestrak {year}")
    e0 = _midnight(epoch)
    src = e0.date() if e0.year == year else _same_day_in(year, e0.date())
    n = (dec31 - src).days + 1 if days is None else _span_days(epoch, days)
    prof = swx.from_celestrak(src, n, path=path).replace(name=f"celestrak {year} from {src.isoformat()}")
    if e0.year == year:
        return prof
    return _relabel(prof, e0, f"replayed from {e0.date().isoformat()}")


# --- how old are the data? ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SolarDataAge:
    """How old the data behind a profile are at an epoch.

    ``file_date``: the data's issue / update date (CelesTrak UPDATED line, an SWPC issue time; for a
    CelesTrak CSV, which has none, the day after its last observation). ``days_after_file``: epoch
    minus file_date in days (> 0: the plan runs on predictions that old at its start).
    ``f107_flags`` / ``ap_flags``: each day's :class:`ValueFlag` names from the epoch's day on.
    """

    source: str
    file_date: date | None
    last_observed: date | None
    epoch: date
    days_after_file: int | None
    f107_flags: tuple[str, ...]
    ap_flags: tuple[str, ...]

    @property
    def counts(self) -> dict[str, dict[str, int]]:
        out: dict[str, dict[str, int]] = {}
        for what, flags in (("f107", self.f107_flags), ("ap", self.ap_flags)):
            out[what] = {f.name.lower(): sum(1 for x in flags if x == f.name.lower()) for f in ValueFlag}
        return out

    @property
    def first_predicted_day(self) -> int | None:
        """Index (from the epoch's day) of the first F10.7 that is not observed/interpolated, or None."""
        for k, x in enumerate(self.f107_flags):
            if x not in ("observed", "interpolated"):
                return k
        return None

    @property
    def message(self) -> str:
        n = len(self.f107_flags)
        c = self.counts["f107"]
        fc = c["predicted"] + c["synthetic"]
        parts = []
        if self.file_date is not None and self.days_after_file is not None:
            if self.days_after_file > 0:
                parts.append(f"the solar data are dated {self.file_date.isoformat()}, {self.days_after_file} days "
                             f"before the epoch {self.epoch.isoformat()}")
            else:
                parts.append(f"the solar data are dated {self.file_date.isoformat()} (epoch {self.epoch.isoformat()})")
        parts.append(f"of {n} days from the epoch, F10.7 is observed on {c['observed']}, interpolated on "
                     f"{c['interpolated']} and a forecast on {fc} (predicted {c['predicted']}, synthetic "
                     f"{c['synthetic']})")
        if fc == n and self.days_after_file is not None and self.days_after_file > 0:
            parts.append(f"every day runs on predictions made {self.days_after_file} days or more before it")
        return "; ".join(parts)

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source, "file_date": self.file_date.isoformat() if self.file_date else None,
                "last_observed": self.last_observed.isoformat() if self.last_observed else None,
                "epoch": self.epoch.isoformat(), "days_after_file": self.days_after_file, "counts": self.counts,
                "first_predicted_day": self.first_predicted_day, "message": self.message}


def data_age(profile: SolarProfile, epoch: datetime | date, days: float = 1.0, *,
             file_date: date | None = None, last_observed: date | None = None) -> SolarDataAge:
    """How old ``profile``'s data are for a plan from ``epoch`` over ``days``: the file date (``file_date``,
    else the profile's ``issued``), and the flag of each day covered (InputError if not covered)."""
    e0 = _midnight(epoch)
    n = _span_days(epoch, days)
    d0 = (e0 - profile.start).days
    if d0 < 0 or d0 + n > profile.n_days:
        raise InputError(f"profile '{profile.name}' covers {profile.start.date().isoformat()}.."
                         f"{(profile.end - timedelta(days=1)).date().isoformat()} but the request needs "
                         f"{e0.date().isoformat()} + {n} days")
    fd = file_date if file_date is not None else (profile.issued.date() if profile.issued else None)
    if last_observed is None:
        obs = np.flatnonzero(profile.f107_flag == int(ValueFlag.OBSERVED))
        last_observed = profile.date_of(int(obs[-1])) if obs.size else None
    s = slice(d0, d0 + n)
    names = {f.value: f.name.lower() for f in ValueFlag}
    return SolarDataAge(source=profile.source, file_date=fd, last_observed=last_observed, epoch=e0.date(),
                        days_after_file=(e0.date() - fd).days if fd else None,
                        f107_flags=tuple(names[int(x)] for x in profile.f107_flag[s]),
                        ap_flags=tuple(names[int(x)] for x in profile.ap_flag[s]))


def celestrak_age(epoch: datetime | date, days: float = 1.0, path: str | Path | None = None) -> SolarDataAge:
    """:func:`data_age` of the CelesTrak data (bundled, or the file ``path``) for ``epoch`` .. + ``days``.

    The file date is its UPDATED line (bundled: 2026-07-01); a CSV file has none, so the day after its
    last observed day stands for it."""
    updated, last_obs = swx.celestrak_file_dates(path)
    e0 = _midnight(epoch)
    prof = swx.from_celestrak(e0.date(), _span_days(epoch, days), path=path)
    fd = updated.date() if updated else (last_obs + timedelta(days=1) if last_obs else None)
    return data_age(prof, epoch, days, file_date=fd, last_observed=last_obs)


# --- splicing: a short-term forecast, then a longer one ---------------------------------------------


def splice(profiles: list[SolarProfile], name: str | None = None) -> SolarProfile:
    """One profile from several, in priority order: each day comes from the first profile that covers it.

    Starts at the first profile's start and runs to the last day any profile covers; the days must be
    contiguous (InputError naming the gap). Flags are kept per day; F10.7a is recomputed as the
    centred 81-day mean of the spliced daily F10.7 (truncated at the ends, as for any user series), so
    a 45-day forecast's F10.7a sees the monthly prediction after it. ``issued``: the first's.
    """
    if not profiles:
        raise InputError("splice: no profiles given")
    start = profiles[0].start
    end = max(p.end for p in profiles)
    n = (end - start).days
    src = np.full(n, -1, dtype=np.int64)
    for k, p in enumerate(profiles):
        d0 = (p.start - start).days
        lo, hi = max(d0, 0), min(d0 + p.n_days, n)
        free = src[lo:hi] < 0
        src[lo:hi][free] = k
    if np.any(src < 0):
        gap = int(np.flatnonzero(src < 0)[0])
        raise InputError(f"splice: no profile covers {(start + timedelta(days=gap)).date().isoformat()} "
                         f"(profiles: {', '.join(p.name for p in profiles)})")
    f107 = np.empty(n)
    ap = np.empty((n, SLOTS_PER_DAY))
    kp = np.empty((n, SLOTS_PER_DAY))
    ff = np.empty(n, np.int8)
    af = np.empty(n, np.int8)
    parts = []
    for k, p in enumerate(profiles):
        days = np.flatnonzero(src == k)
        if days.size == 0:
            continue
        idx = days - (p.start - start).days
        f107[days], ap[days], kp[days] = p.f107_sfu[idx], p.ap[idx], p.kp[idx]
        ff[days], af[days] = p.f107_flag[idx], p.ap_flag[idx]
        first_d = (start + timedelta(days=int(days[0]))).date().isoformat()
        last_d = (start + timedelta(days=int(days[-1]))).date().isoformat()
        parts.append(f"{first_d}..{last_d} from [{p.source}]")
    return SolarProfile(name=name or " + ".join(p.name for p in profiles), start=start, f107_sfu=f107,
                        f107a_sfu=centred_mean(f107), ap=ap, kp=kp, f107_flag=ff, ap_flag=af,
                        source="spliced: " + "; ".join(parts) + "; F10.7a = centred 81-day mean of the spliced F10.7",
                        issued=profiles[0].issued)


# --- the one syntax ----------------------------------------------------------------------------------

_YEAR_RE = re.compile(r"^\d{4}$")
_RANGE_RE = re.compile(r"^(\d{4}-\d{2}-\d{2})\.\.(\d{4}-\d{2}-\d{2})$")
DEFAULT_PRESET_DAYS = 366


def _split_modifiers(spec: str) -> tuple[str, int, float | None]:
    base, *mods = spec.split("@")
    shift, scale = 0, None
    for mod in mods:
        key, _, val = mod.partition("=")
        if key == "shift":
            try:
                shift = int(val)
            except ValueError as exc:
                raise InputError(f"profile shift: '{val}' is not an integer") from exc
            if not 0 <= shift <= 3650:
                raise InputError(f"profile shift: {shift} is outside 0..3650")
        elif key == "scale":
            try:
                scale = float(val)
            except ValueError as exc:
                raise InputError(f"profile scale: '{val}' is not a number") from exc
            if not (math.isfinite(scale) and scale > 0.0):
                raise InputError(f"profile scale: {val} must be a finite number > 0")
        else:
            raise InputError(f"profile: modifier '@{mod}' is not one of @shift=N, @scale=k")
    return base.strip(), shift, scale


def _from_dated(prof: SolarProfile, epoch: datetime | date | None, days: float | None, shift: int) -> SolarProfile:
    """Slice a dated profile (a file's) to [epoch, epoch + days], the values taken ``shift`` days ahead."""
    e0 = prof.start if epoch is None else _midnight(epoch)
    d0 = (e0 - prof.start).days + shift
    n = (prof.n_days - d0) if days is None else _span_days(e0 if epoch is None else epoch, days)
    last = (prof.end - timedelta(days=1)).date().isoformat()
    if d0 < 0 or n < 1 or d0 + n > prof.n_days:
        need_from = (e0 + timedelta(days=shift)).date().isoformat()
        raise InputError(f"profile '{prof.name}' covers {prof.start.date().isoformat()}..{last} but the request "
                         f"needs {need_from} + {max(n, 1)} days" + (f" (@shift={shift})" if shift else ""))
    out = prof.slice_days(d0, n)
    return out.replace(start=e0) if shift else out


def solar_profile_from_spec(spec: str, *, epoch: datetime | date | None = None,
                            days: float | None = None) -> SolarProfile:
    """The one solar-profile syntax of every command (``--profile``, ``--forecast``) and of the API.

    ``spec`` is one of

    * a preset name (``moderate``, ``critical``, ``critical_360``, ``quiet``): synthetic, starting at the
      epoch's day (default 2001-01-01) for ``days`` (default 366);
    * ``celestrak`` (the bundled CelesTrak data from the epoch's day; default epoch: the first predicted
      day of the file) or ``celestrak:YYYY-MM-DD`` (from that day);
    * a year ``2003``: that calendar year (see :func:`celestrak_year`; the epoch follows the year unless
      given; an epoch in another year replays the year from the same day of year);
    * a range ``2003-03-01..2003-09-01`` (inclusive; :func:`celestrak_range`);
    * a path to a file, recognised by content (:func:`detect_file_kind`): NOAA SWPC 27-day outlook, 45-day
      forecast or predicted-solar-cycle JSON, a CelesTrak SW-All file (CSV or text), or a day series
      ``.csv`` / ``.json`` (:func:`models.spaceweather.from_csv` / ``from_json``, as ``budget --profile``
      accepts). A file is dated: the profile is sliced from the epoch's day (default: the file's
      first day), for ``days`` (default: to the file's end), InputError naming the coverage if short;

    or several of these joined by ``+`` (:func:`splice`: each day from the first that covers it, e.g.
    ``45-day-ap-forecast.txt+predicted-solar-cycle.json`` or ``27-day-outlook.txt+celestrak``), each
    built from the epoch (a file from its epoch day to its end);

    followed by optional modifiers (forecast-error experiments, as ``simulate --forecast`` has them):
    ``@shift=N`` the series N days ahead (values of day d + N on day d; a preset's 27-day oscillation
    phase-shifted) and ``@scale=k`` (F10.7 and F10.7a times k, flagged SYNTHETIC).

    The profile starts at the UTC midnight of the epoch's day and covers ``[epoch, epoch + days]``
    (``ceil`` of whole days; add a margin to ``days`` if the caller needs one).
    """
    if not isinstance(spec, str) or not spec.strip():
        raise InputError(f"profile = {spec!r} must be a non-empty string (a preset, a year, a range or a file)")
    base, shift, scale = _split_modifiers(spec.strip())
    if days is not None:
        _span_days(epoch or date(2000, 1, 1), days)  # validates days
    prof: SolarProfile
    if "+" in base and not Path(base).is_file():
        pieces = [solar_profile_from_spec(part, epoch=epoch) for part in base.split("+")]
        prof = _from_dated(splice(pieces), epoch, days, shift)
    elif base in PRESET_NAMES:
        start = _midnight(epoch) if epoch is not None else swx.DEFAULT_PRESET_START
        n = DEFAULT_PRESET_DAYS if days is None else _span_days(epoch or start, days)
        prof = swx.preset(base, start=start - timedelta(days=shift), days=n + shift)
        if shift:
            prof = prof.slice_days(shift, n)
    elif base == "celestrak" or base.startswith("celestrak:"):
        first, last = swx.celestrak_coverage()
        if base == "celestrak":
            e0 = _midnight(epoch) if epoch is not None else _first_predicted_midnight()
        else:
            try:
                e0 = _midnight(date.fromisoformat(base.split(":", 1)[1]))
            except ValueError as exc:
                raise InputError(f"profile = {base!r}: the date after 'celestrak:' is not YYYY-MM-DD") from exc
        n = (last - e0.date()).days + 1 - shift if days is None else _span_days(epoch or e0, days)
        prof = swx.from_celestrak(e0.date() + timedelta(days=shift), max(n, 1))
        prof = prof.replace(start=e0) if shift else prof
    elif _YEAR_RE.match(base):
        prof = _shifted_celestrak(lambda e, d: celestrak_year(int(base), epoch=e, days=d), epoch, days, shift)
    elif _RANGE_RE.match(base):
        m = _RANGE_RE.match(base)
        assert m is not None
        try:
            first_d, last_d = date.fromisoformat(m.group(1)), date.fromisoformat(m.group(2))
        except ValueError as exc:
            raise InputError(f"profile = {base!r}: {exc} (a range is YYYY-MM-DD..YYYY-MM-DD)") from exc
        prof = _shifted_celestrak(lambda e, d: celestrak_range(first_d, last_d, epoch=e, days=d), epoch, days, shift)
    elif Path(base).is_file():
        prof = _from_dated(profile_from_file(base), epoch, days, shift)
    else:
        looks_like_path = "/" in base or "." in base
        hint = f"file {base!r} does not exist" if looks_like_path else f"{base!r} is not recognised"
        raise InputError(f"profile: {hint}; allowed: a preset ({', '.join(PRESET_NAMES)}), celestrak, "
                         "celestrak:YYYY-MM-DD, a year YYYY, a range YYYY-MM-DD..YYYY-MM-DD, or a file (SWPC "
                         "27-day / 45-day / predicted-solar-cycle, CelesTrak SW-All, .csv/.json), with optional "
                         "@shift=N, @scale=k")
    if shift and not prof.name.endswith(f"@shift={shift}"):
        prof = prof.replace(name=f"{prof.name}@shift={shift}")
    if scale is not None and scale != 1.0:
        prof = prof.scaled(f107_factor=scale, name=spec.strip())
    return prof


def _shifted_celestrak(build: Any, epoch: datetime | date | None, days: float | None, shift: int) -> SolarProfile:
    """A year / range profile, with values taken ``shift`` days ahead (the base built ``shift`` days longer)."""
    if not shift:
        prof: SolarProfile = build(epoch, days)
        return prof
    long = build(epoch, None if days is None else days + shift)
    n = long.n_days - shift if days is None else _span_days(epoch or long.start, days)
    if n < 1:
        raise InputError(f"profile @shift={shift}: the profile has only {long.n_days} days")
    out: SolarProfile = long.slice_days(shift, n).replace(start=long.start)
    return out


@lru_cache(maxsize=1)
def _first_predicted_midnight() -> datetime:
    first, last = swx.celestrak_coverage()
    prof = swx.from_celestrak(first, (last - first).days + 1)
    forecast = ~np.isin(prof.f107_flag, (int(ValueFlag.OBSERVED), int(ValueFlag.INTERPOLATED)))
    d = prof.date_of(int(np.argmax(forecast))) if forecast.any() else last
    return datetime(d.year, d.month, d.day, tzinfo=UTC)
