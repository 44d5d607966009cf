"""Initial states as operators have them: a two-line element set, a CCSDS OPM, a state in a named frame.

Every function returns a :class:`CartesianState`: the osculating state in EME2000 (mean equator and
equinox of J2000, the project's inertial frame) at a UTC epoch, in m and m/s, with a ``source`` line
for provenance. Keplerian elements (mean or osculating) -> Cartesian are ``models.elements``'.

Methods
-------
* **TLE -> TEME** by SGP4 (``sgp4`` package, Vallado's C++ port, WGS-72 constants as the element sets
  are fitted with; Vallado, Crawford, Hujsak & Kelso 2006, "Revisiting Spacetrack Report #3",
  AIAA 2006-6753), at the element set's epoch or any other.
* **TEME -> EME2000** as Vallado does (*Fundamentals of Astrodynamics*, 4th ed., sec. 3.7 and
  Example 3-15; ``teme2eci``): r_J2000 = P(IAU-76) N(IAU-80) R3(-Eq_eq) r_TEME, with the full 106-term
  IAU-1980 nutation series and the 1976 precession from ERFA (``pyerfa``: eraNut80, eraObl80,
  eraNumat, eraPmat76) at TT, and the equation of the equinoxes of the *geometric* term only,
  Eq_eq = Delta-psi cos(eps_mean) (TEME's definition, Vallado 2006 sec. "TEME"). Optional
  ``ddpsi``/``ddeps`` (the IERS celestial-pole offsets of the FK5 theory) give Vallado's "GCRF"
  column instead. The velocity is rotated with the same matrix (the matrix's rate, ~1e-11 rad/s, is
  neglected: < 1 mm/s). Accuracy against Vallado Example 3-15: the J2000 vector printed to 0.1 m is
  reproduced to its printed digits (tests/models/test_initial_state.py).
* **GCRF/ICRF -> EME2000** by the IERS 2003 frame-bias matrix (ERFA eraBp00; 23 mas, ~0.8 m at 7000 km).
* **UTC -> TT**: leap seconds from ERFA's table (eraDat) + 32.184 s.
* **OPM** (CCSDS 502.0-B-3, KVN): ``EPOCH``, ``REF_FRAME`` (EME2000 / J2000, GCRF / GCRS / ICRF, TEME),
  ``CENTER_NAME`` EARTH, ``TIME_SYSTEM`` (UTC, TAI, TT, GPS), ``X`` .. ``Z_DOT`` in km and km/s (units
  in brackets optional; any other unit refused). Other keywords (elements, spacecraft, maneuvers)
  are read past; a state vector is what an initial state needs.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import numpy.typing as npt

from models.errors import InputError
from models.timescale import TT_MINUS_TAI_S, tai_minus_utc_s

FloatArray = npt.NDArray[np.float64]

GPS_MINUS_TAI_S = -19.0  # s, GPS = TAI - 19 s (GPS time origin 1980-01-06)
JD_UNIX_EPOCH = 2440587.5  # Julian date of 1970-01-01T00:00:00
FRAMES = ("EME2000", "J2000", "GCRF", "GCRS", "ICRF", "TEME")
TIME_SYSTEMS = ("UTC", "TAI", "TT", "GPS")
LEO_RADIUS_RANGE_M = (6.4e6, 1.0e8)  # m, |r| accepted (above the surface, below ~15 Earth radii)
SPEED_RANGE_MPS = (1.0e3, 1.2e4)  # m/s, |v| accepted for an Earth orbit


@dataclass(frozen=True, eq=False)
class CartesianState:
    """Osculating EME2000 state at ``epoch`` (timezone-aware UTC): ``r_eci_m`` (m), ``v_eci_mps`` (m/s)."""

    epoch: datetime
    r_eci_m: FloatArray
    v_eci_mps: FloatArray
    source: str
    frame: str = "EME2000"

    def __post_init__(self) -> None:
        if not isinstance(self.epoch, datetime) or self.epoch.utcoffset() is None:
            raise InputError(f"epoch = {self.epoch!r} must be a timezone-aware datetime (UTC)")
        object.__setattr__(self, "epoch", self.epoch.astimezone(UTC))
        for name, lim, unit in (("r_eci_m", LEO_RADIUS_RANGE_M, "m"), ("v_eci_mps", SPEED_RANGE_MPS, "m/s")):
            v = np.array(getattr(self, name), dtype=np.float64)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise InputError(f"{name} = {v.tolist()!r} must be 3 finite numbers")
            norm = float(np.linalg.norm(v))
            if not lim[0] <= norm <= lim[1]:
                raise InputError(f"|{name}| = {norm:.6g} {unit} is outside the allowed range {lim[0]:g}..{lim[1]:g} "
                                 f"{unit} (units: m and m/s)")
            v.setflags(write=False)
            object.__setattr__(self, name, v)

    def as_dict(self) -> dict[str, object]:
        """The API's Cartesian initial state (``frame``, ``epoch``, ``position_m``, ``velocity_mps``)."""
        return {"kind": "cartesian", "frame": self.frame, "epoch": self.epoch.isoformat(),
                "position_m": [float(x) for x in self.r_eci_m], "velocity_mps": [float(x) for x in self.v_eci_mps]}


# --- time ------------------------------------------------------------------------------------------


def _jd_pair(t: datetime) -> tuple[float, float]:
    """(2451545.0-ish integer part, fraction) Julian date of a UTC datetime, split for precision."""
    t = t.astimezone(UTC)
    midnight = datetime(t.year, t.month, t.day, tzinfo=UTC)
    days = (midnight - datetime(1970, 1, 1, tzinfo=UTC)).days
    frac = (t - midnight).total_seconds() / 86400.0
    return JD_UNIX_EPOCH + days, frac


def tt_jd(t: datetime) -> tuple[float, float]:
    """Two-part Julian date in TT of the UTC instant ``t``."""
    jd1, jd2 = _jd_pair(t)
    return jd1, jd2 + (tai_minus_utc_s(t) + TT_MINUS_TAI_S) / 86400.0


# --- frames ----------------------------------------------------------------------------------------


def _rot3(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def teme_to_eme2000_matrix(epoch: datetime, ddpsi_rad: float = 0.0, ddeps_rad: float = 0.0) -> FloatArray:
    """M with r_EME2000 = M r_TEME at the UTC ``epoch`` (Vallado's teme2eci, IAU-76/80; see the module)."""
    import erfa

    d1, d2 = tt_jd(epoch)
    dpsi, deps = erfa.nut80(d1, d2)  # IAU 1980 nutation, 106 terms
    dpsi, deps = dpsi + ddpsi_rad, deps + ddeps_rad
    eps_mean = erfa.obl80(d1, d2)  # IAU 1980 mean obliquity
    n_tod_from_mod = erfa.numat(eps_mean, dpsi, deps)  # v_TOD = N v_MOD
    p_mod_from_j2000 = erfa.pmat76(d1, d2)  # v_MOD = P v_J2000 (IAU 1976)
    eq_eq = dpsi * math.cos(eps_mean)  # geometric equation of the equinoxes (TEME: no kinematic terms)
    tod_from_teme = _rot3(-eq_eq)  # TEME's x is the mean equinox, TOD's the true one
    m: FloatArray = p_mod_from_j2000.T @ n_tod_from_mod.T @ tod_from_teme
    return m


def gcrf_to_eme2000_matrix(epoch: datetime) -> FloatArray:
    """Frame bias B with r_EME2000 = B r_GCRF (IERS 2003, ERFA eraBp00; constant to 1e-15 over decades)."""
    import erfa

    rb, _, _ = erfa.bp00(*tt_jd(epoch))
    out: FloatArray = np.array(rb)
    return out


def to_eme2000(frame: str, epoch: datetime, r_m: npt.ArrayLike, v_mps: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """A state in ``frame`` (one of :data:`FRAMES`) rotated to EME2000 (J2000 is EME2000; GCRS/ICRF as GCRF)."""
    f = frame.strip().upper()
    r = np.asarray(r_m, dtype=np.float64)
    v = np.asarray(v_mps, dtype=np.float64)
    if f in ("EME2000", "J2000"):
        return r.copy(), v.copy()
    if f in ("GCRF", "GCRS", "ICRF"):
        m = gcrf_to_eme2000_matrix(epoch)
    elif f == "TEME":
        m = teme_to_eme2000_matrix(epoch)
    else:
        raise InputError(f"frame = {frame!r} is not one of {', '.join(FRAMES)}")
    return m @ r, m @ v


# --- two-line elements -----------------------------------------------------------------------------


def _tle_checksum(line: str) -> int:
    return sum(int(c) if c.isdigit() else 1 if c == "-" else 0 for c in line[:68]) % 10


def _tle_lines(text: str) -> tuple[str, str, str | None]:
    rows = [ln.rstrip() for ln in text.strip("\n").splitlines() if ln.strip()]
    name = None
    if len(rows) == 3:
        name, rows = rows[0].strip().removeprefix("0 ").strip(), rows[1:]
    if len(rows) != 2:
        raise InputError(f"TLE: {len(rows)} non-empty lines; a two-line element set has lines '1 ...' and '2 ...' "
                         "(optionally after a name line)")
    for no, ln in enumerate(rows, start=1):
        if not ln.startswith(f"{no} ") or len(ln) < 69:
            raise InputError(f"TLE line {no}: must start with '{no} ' and hold 69 columns (has {len(ln)})")
        if ln[68].isdigit() and int(ln[68]) != _tle_checksum(ln):
            raise InputError(f"TLE line {no}: checksum (column 69) is {ln[68]}, the line's digits give "
                             f"{_tle_checksum(ln)}")
    if rows[0][2:7] != rows[1][2:7]:
        raise InputError(f"TLE: line 1 is satellite {rows[0][2:7].strip()}, line 2 satellite {rows[1][2:7].strip()}")
    return rows[0], rows[1], name


def tle_epoch(line1: str, line2: str) -> datetime:
    """UTC epoch of a two-line element set."""
    from sgp4.api import WGS72, Satrec

    sat = Satrec.twoline2rv(line1, line2, WGS72)
    base = datetime(1970, 1, 1, tzinfo=UTC)
    days = (sat.jdsatepoch - JD_UNIX_EPOCH) + sat.jdsatepochF
    # round to the microsecond: the TLE's epoch is given to 1e-8 day (~1 ms)
    return base + timedelta(microseconds=round(days * 86400e6))


def teme_from_tle(tle: str, epoch: datetime | None = None) -> tuple[datetime, FloatArray, FloatArray]:
    """SGP4 state (TEME, m and m/s) of a TLE (2 lines, or 3 with a name) at ``epoch`` (default its own)."""
    from sgp4.api import SGP4_ERRORS, WGS72, Satrec

    l1, l2, _ = _tle_lines(tle)
    sat = Satrec.twoline2rv(l1, l2, WGS72)
    t = tle_epoch(l1, l2) if epoch is None else epoch
    if t.utcoffset() is None:
        raise InputError(f"epoch = {t.isoformat()} must be timezone-aware (UTC)")
    if sat.error:
        raise InputError(f"TLE: SGP4 rejected the element set ({SGP4_ERRORS.get(sat.error, sat.error)})")
    jd, fr = _jd_pair(t)
    err, r_km, v_kms = sat.sgp4(jd, fr)
    if err:
        raise InputError(f"TLE at {t.isoformat()}: SGP4 error {err}: {SGP4_ERRORS.get(err, 'unknown')}")
    return t, np.array(r_km) * 1e3, np.array(v_kms) * 1e3


def state_from_tle(tle: str, epoch: datetime | None = None) -> CartesianState:
    """EME2000 state from a two-line element set (through SGP4 and TEME -> EME2000), at ``epoch``
    (default the element set's epoch; SGP4 errors grow ~1 km/day away from it)."""
    l1, l2, name = _tle_lines(tle)
    t, r, v = teme_from_tle(tle, epoch)
    r2, v2 = to_eme2000("TEME", t, r, v)
    label = f"{name} " if name else ""
    src = (f"TLE {label}(satellite {l1[2:7].strip()}, element-set epoch {tle_epoch(l1, l2).isoformat()}) by SGP4 "
           f"(sgp4 {_sgp4_version()}, WGS-72) at {t.isoformat()}, TEME -> EME2000 (IAU-76/80, Vallado)")
    return CartesianState(epoch=t, r_eci_m=r2, v_eci_mps=v2, source=src)


def _sgp4_version() -> str:
    import sgp4

    return str(sgp4.__version__)


# --- CCSDS OPM (KVN) -------------------------------------------------------------------------------

_KVN = re.compile(r"^([A-Z][A-Z0-9_]*)\s*=\s*(.*?)\s*(?:\[([^\]]*)\])?\s*$")
_OPM_STATE = {"X": "km", "Y": "km", "Z": "km", "X_DOT": "km/s", "Y_DOT": "km/s", "Z_DOT": "km/s"}


def _opm_time(text: str, no: int) -> datetime:
    t = text.strip().rstrip("Z")
    for fmt in ("%Y-%m-%dT%H:%M:%S.%f", "%Y-%m-%dT%H:%M:%S", "%Y-%jT%H:%M:%S.%f", "%Y-%jT%H:%M:%S"):
        try:
            return datetime.strptime(t, fmt).replace(tzinfo=UTC)
        except ValueError:
            continue
    raise InputError(f"OPM line {no}: EPOCH = {text!r} is not a CCSDS time (YYYY-MM-DDThh:mm:ss[.d] or YYYY-DDDT...)")


def state_from_opm(opm: str | Path) -> CartesianState:
    """EME2000 state from a CCSDS OPM in KVN (text, or a path to a file); see the module for what is read."""
    name = "OPM"
    text = str(opm)
    if isinstance(opm, Path) or ("\n" not in text and Path(text).is_file()):
        p = Path(opm)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise InputError(f"path = {str(p)!r} cannot be read: {exc.strerror}") from exc
        name = f"OPM {p.name}"
    vals: dict[str, tuple[str, str | None, int]] = {}
    for no, raw in enumerate(text.splitlines(), start=1):
        ln = raw.strip()
        if not ln or ln.startswith("COMMENT"):
            continue
        m = _KVN.match(ln)
        if m is None:
            raise InputError(f"{name} line {no}: {ln[:60]!r} is not 'KEYWORD = value [unit]'")
        key, value, unit = m.group(1), m.group(2), m.group(3)
        if key in vals and (key in _OPM_STATE or key in ("EPOCH", "REF_FRAME", "TIME_SYSTEM", "CENTER_NAME")):
            raise InputError(f"{name} line {no}: {key} given twice (first on line {vals[key][2]}); this reads "
                             "one state vector")
        vals.setdefault(key, (value, unit, no))
    if "CCSDS_OPM_VERS" not in vals:
        raise InputError(f"{name}: no CCSDS_OPM_VERS line; not an OPM in KVN")
    for key in ("EPOCH", "REF_FRAME", "TIME_SYSTEM", "CENTER_NAME", *_OPM_STATE):
        if key not in vals:
            raise InputError(f"{name}: {key} is missing (an OPM state vector needs EPOCH, REF_FRAME, TIME_SYSTEM, "
                             "CENTER_NAME and X, Y, Z, X_DOT, Y_DOT, Z_DOT)")
    center, _, c_no = vals["CENTER_NAME"]
    if center.upper() != "EARTH":
        raise InputError(f"{name} line {c_no}: CENTER_NAME = {center!r}; only EARTH is supported")
    frame, _, f_no = vals["REF_FRAME"]
    if frame.upper() not in FRAMES:
        raise InputError(f"{name} line {f_no}: REF_FRAME = {frame!r} is not one of {', '.join(FRAMES)}")
    ts, _, t_no = vals["TIME_SYSTEM"]
    if ts.upper() not in TIME_SYSTEMS:
        raise InputError(f"{name} line {t_no}: TIME_SYSTEM = {ts!r} is not one of {', '.join(TIME_SYSTEMS)}")
    ep_text, _, e_no = vals["EPOCH"]
    t = _opm_time(ep_text, e_no)
    if ts.upper() != "UTC":  # to UTC: the leap-second count at the (nearly same) instant
        offset = {"TAI": 0.0, "TT": TT_MINUS_TAI_S, "GPS": GPS_MINUS_TAI_S}[ts.upper()]
        t = t - timedelta(seconds=offset + tai_minus_utc_s(t))
    xyz = []
    for key, unit_ok in _OPM_STATE.items():
        value, unit, no = vals[key]
        if unit is not None and unit.strip().lower() != unit_ok:
            raise InputError(f"{name} line {no}: {key} unit [{unit}] is not [{unit_ok}]")
        try:
            x = float(value)
        except ValueError as exc:
            raise InputError(f"{name} line {no}: {key} = {value!r} is not a number") from exc
        if not math.isfinite(x):
            raise InputError(f"{name} line {no}: {key} = {value!r} is not finite")
        xyz.append(x * 1e3)
    r, v = to_eme2000(frame, t, xyz[:3], xyz[3:])
    src = f"{name} (REF_FRAME {frame.upper()}, TIME_SYSTEM {ts.upper()}, EPOCH {ep_text.strip()})"
    if frame.upper() not in ("EME2000", "J2000"):
        src += f", {frame.upper()} -> EME2000"
    return CartesianState(epoch=t, r_eci_m=r, v_eci_mps=v, source=src)


def state_from_cartesian(frame: str, epoch: datetime, r_m: npt.ArrayLike, v_mps: npt.ArrayLike,
                         source: str = "Cartesian state") -> CartesianState:
    """A Cartesian state in a named frame (:data:`FRAMES`, SI units) as an EME2000 :class:`CartesianState`."""
    if not isinstance(epoch, datetime) or epoch.utcoffset() is None:
        raise InputError(f"epoch = {epoch!r} must be a timezone-aware datetime (UTC)")
    r, v = to_eme2000(frame, epoch, r_m, v_mps)
    suffix = "" if frame.strip().upper() in ("EME2000", "J2000") else f", {frame.strip().upper()} -> EME2000"
    return CartesianState(epoch=epoch, r_eci_m=r, v_eci_mps=v, source=f"{source} ({frame.strip().upper()}{suffix})")
