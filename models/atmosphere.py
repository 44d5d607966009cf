"""Atmospheric density: NRLMSIS via pymsis (validated, batched), Vallado's exponential model, and a
per-day density table along a sun-synchronous orbit for the truth propagator.

pymsis computes in float32 and accepts out-of-range indices silently; every input is checked here
before the call, and the F10.7/F10.7a/ap indices are always passed explicitly (pymsis would
otherwise try to download them).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from typing import Any

import numpy as np
import numpy.typing as npt

from models.errors import InputError
from models.spaceweather import AP_RANGE, F107_RANGE_SFU, SolarProfile

FloatArray = npt.NDArray[np.float64]

ALT_RANGE_KM = (0.0, 1000.0)  # km, NRLMSIS / exponential-model range handled here
LAT_RANGE_DEG = (-90.0, 90.0)  # deg, geodetic latitude
MSIS_VERSIONS = {0.0: "NRLMSISE-00", 2.0: "NRLMSIS 2.0", 2.1: "NRLMSIS 2.1"}
_PYMSIS_VERSION_ARG = {0.0: "0", 2.0: "2.0", 2.1: "2.1"}  # pymsis matches on these strings
TWO_PI = 2.0 * math.pi
_UNIFORM_RTOL = 1e-9  # relative tolerance on grid spacing uniformity

# Vallado, Fundamentals of Astrodynamics and Applications, 4th ed. (2013), Table 8-4
# "Exponential atmospheric model": base altitude h0 (km), nominal density rho0 (kg/m^3),
# scale height H (km); rho(h) = rho0 exp(-(h - h0)/H) for h0 <= h < next h0.
_VALLADO_TABLE_8_4 = (
    (0.0, 1.225, 7.249), (25.0, 3.899e-2, 6.349), (30.0, 1.774e-2, 6.682), (40.0, 3.972e-3, 7.554),
    (50.0, 1.057e-3, 8.382), (60.0, 3.206e-4, 7.714), (70.0, 8.770e-5, 6.549), (80.0, 1.905e-5, 5.799),
    (90.0, 3.396e-6, 5.382), (100.0, 5.297e-7, 5.877), (110.0, 9.661e-8, 7.263),
    (120.0, 2.438e-8, 9.473), (130.0, 8.484e-9, 12.636), (140.0, 3.845e-9, 16.149),
    (150.0, 2.070e-9, 22.523), (180.0, 5.464e-10, 29.740), (200.0, 2.789e-10, 37.105),
    (250.0, 7.248e-11, 45.546), (300.0, 2.418e-11, 53.628), (350.0, 9.518e-12, 53.298),
    (400.0, 3.725e-12, 58.515), (450.0, 1.585e-12, 60.828), (500.0, 6.967e-13, 63.822),
    (600.0, 1.454e-13, 71.835), (700.0, 3.614e-14, 88.667), (800.0, 1.170e-14, 124.64),
    (900.0, 5.245e-15, 181.05), (1000.0, 3.019e-15, 268.00),
)


def _exponential_table_si() -> FloatArray:
    t = np.array(_VALLADO_TABLE_8_4, dtype=np.float64)
    t[:, 0] *= 1e3
    t[:, 2] *= 1e3
    t.setflags(write=False)
    return t


EXPONENTIAL_TABLE_SI = _exponential_table_si()
"""Read-only (28, 3) float64: rows (base altitude m, nominal density kg/m^3, scale height m)."""


# --- input checks ----------------------------------------------------------------------------------


def _check(name: str, values: FloatArray, lo: float, hi: float, unit: str) -> None:
    bad = ~np.isfinite(values) | (values < lo) | (values > hi)
    if np.any(bad):
        i = int(np.argmax(bad.ravel()))
        v = float(values.ravel()[i])
        what = "is not finite" if not math.isfinite(v) else "is outside the allowed range"
        raise InputError(f"{name} = {v!r} (element {i}) {what}; allowed range {lo:g}..{hi:g} {unit}".rstrip())


def _to_datetime64(dates: Any) -> npt.NDArray[np.datetime64]:
    """UTC instants as datetime64[ms]; tz-aware datetimes are converted to UTC first."""
    def conv(x: Any) -> Any:
        if isinstance(x, datetime):
            if x.tzinfo is not None:
                x = x.astimezone(UTC).replace(tzinfo=None)
            return np.datetime64(x, "ms")
        return x

    if isinstance(dates, datetime):
        arr = np.asarray(conv(dates))
    elif isinstance(dates, list | tuple):
        arr = np.asarray([conv(x) for x in dates])
    else:
        arr = np.asarray(dates)
    try:
        out = arr.astype("datetime64[ms]")
    except (TypeError, ValueError) as exc:
        raise InputError(f"dates: dtype {arr.dtype} cannot be read as UTC datetime64") from exc
    if np.any(np.isnat(out)):
        raise InputError("dates: NaT (not-a-time) values are not allowed")
    return out


def _version_key(version: float) -> float:
    try:
        v = float(version)
    except (TypeError, ValueError) as exc:
        raise InputError(f"version = {version!r} is not one of 0, 2.0, 2.1") from exc
    for key in MSIS_VERSIONS:
        if abs(v - key) < 1e-9:
            return key
    raise InputError(f"version = {version!r} is not one of 0 (NRLMSISE-00), 2.0, 2.1 (NRLMSIS 2.1)")


def msis_model_name(version: float = 2.1) -> str:
    return MSIS_VERSIONS[_version_key(version)]


# --- NRLMSIS ---------------------------------------------------------------------------------------


def msis_density(dates: Any, lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, alt_km: npt.ArrayLike,
                 f107_sfu: npt.ArrayLike, f107a_sfu: npt.ArrayLike, ap: npt.ArrayLike,
                 version: float = 2.1) -> FloatArray:
    """Total mass density (kg/m^3) from NRLMSIS, one vectorised pymsis call for all points.

    All arguments broadcast together (point-by-point, "fly-through" mode); the result has the
    broadcast shape. ``lat_deg``/``alt_km`` are geodetic (WGS-84), ``lon_deg`` east.
    ``f107_sfu`` is passed as pymsis' ``f107s``, i.e. it should be the *previous day's* daily F10.7;
    ``f107a_sfu`` the centred 81-day mean; ``ap`` the daily Ap (daily-Ap mode: pymsis' storm-time
    3-hourly history is not used). ``version``: 2.1 (NRLMSIS 2.1, default), 2.0, or 0 (NRLMSISE-00).
    """
    import pymsis

    key = _version_key(version)
    d = _to_datetime64(dates)
    arrays = [np.asarray(a, dtype=np.float64) for a in (lat_deg, lon_deg, alt_km, f107_sfu, f107a_sfu, ap)]
    try:
        bd, lat, lon, alt, f107, f107a, apd = np.broadcast_arrays(d, *arrays)
    except ValueError as exc:
        shapes = ", ".join(str(np.shape(a)) for a in (d, *arrays))
        raise InputError(f"dates, lat_deg, lon_deg, alt_km, f107_sfu, f107a_sfu, ap: shapes {shapes} "
                         "do not broadcast together") from exc
    shape = bd.shape
    _check("lat_deg", lat, *LAT_RANGE_DEG, "deg")
    _check("lon_deg", lon, -360.0, 360.0, "deg")
    _check("alt_km", alt, *ALT_RANGE_KM, "km")
    _check("f107_sfu", f107, *F107_RANGE_SFU, "sfu")
    _check("f107a_sfu", f107a, *F107_RANGE_SFU, "sfu")
    _check("ap", apd, *AP_RANGE, "")
    n = int(np.prod(shape)) if shape else 1
    if n == 0:
        return np.zeros(shape)
    flat = [np.ascontiguousarray(a).reshape(n) for a in (bd, lon, lat, alt, f107, f107a, apd)]
    aps = np.repeat(flat[6][:, None], 7, axis=1)
    out = pymsis.calculate(flat[0], flat[1], flat[2], flat[3], flat[4], flat[5], aps,
                           version=_PYMSIS_VERSION_ARG[key])
    rho = np.asarray(out, dtype=np.float64).reshape(n, -1)[:, int(pymsis.Variable.MASS_DENSITY)]
    bad = ~np.isfinite(rho) | (rho <= 0.0)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise RuntimeError(f"{MSIS_VERSIONS[key]} returned density {rho[i]!r} at point {i} "
                           f"(date {flat[0][i]}, lat {flat[2][i]:g} deg, lon {flat[1][i]:g} deg, "
                           f"alt {flat[3][i]:g} km)")
    return rho.reshape(shape)


# --- exponential model -----------------------------------------------------------------------------


def exponential_density(alt_m: npt.ArrayLike) -> FloatArray:
    """Vallado's exponential model (Table 8-4), kg/m^3, vectorised over ``alt_m`` (0..1000 km)."""
    h = np.asarray(alt_m, dtype=np.float64)
    _check("alt_m", h, ALT_RANGE_KM[0] * 1e3, ALT_RANGE_KM[1] * 1e3, "m")
    tab = EXPONENTIAL_TABLE_SI
    j = np.searchsorted(tab[:, 0], h, side="right") - 1
    rho: FloatArray = tab[j, 1] * np.exp(-(h - tab[j, 0]) / tab[j, 2])
    return rho


# --- density table along a sun-synchronous orbit ---------------------------------------------------


def uniform_u_grid(n_u: int) -> FloatArray:
    """``n_u`` uniform arguments of latitude over [0, 2 pi): u_k = 2 pi k / n_u."""
    if n_u < 3:
        raise InputError(f"n_u = {n_u} is outside the allowed range >= 3")
    return TWO_PI * np.arange(n_u, dtype=np.float64) / n_u


def uniform_alt_grid(alt_min_m: float, alt_max_m: float, n_alt: int) -> FloatArray:
    """``n_alt`` uniform altitudes from ``alt_min_m`` to ``alt_max_m`` inclusive."""
    if n_alt < 2:
        raise InputError(f"n_alt = {n_alt} is outside the allowed range >= 2")
    return np.linspace(float(alt_min_m), float(alt_max_m), int(n_alt))


def sso_point(inclination_rad: float, ltan_h: float, u_rad: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Latitude (deg) and local solar time (h) of the point at argument of latitude ``u_rad``.

    lat = asin(sin i sin u); LST = ltan + atan2(cos i sin u, cos u) * 24 / (2 pi)  (mod 24).
    The orbit plane is fixed in local time (sun-synchronous), so both depend on ``u`` only.
    """
    u = np.asarray(u_rad, dtype=np.float64)
    si, ci = math.sin(inclination_rad), math.cos(inclination_rad)
    lat = np.degrees(np.arcsin(np.clip(si * np.sin(u), -1.0, 1.0)))
    lst = np.mod(ltan_h + np.arctan2(ci * np.sin(u), np.cos(u)) * 24.0 / TWO_PI, 24.0)
    return lat, lst


@dataclass(frozen=True, eq=False)
class DensityTable:
    """log(rho / (kg m^-3)) (natural log) per day, argument of latitude and altitude.

    ``log_rho[d, k, j]`` is the value at 12:00 UT of day ``d`` (i.e. ``t = (d + 0.5) * 86400`` s after
    ``start``), ``u = u_grid_rad[k]`` (uniform over [0, 2 pi)), altitude ``alt_grid_m[j]`` (uniform,
    geodetic). Arrays are read-only, float64, C-contiguous, so a compiled kernel can read them:
    ``k = floor(u / du_rad) mod n_u``, ``j = floor((alt - alt0_m) / dalt_m)``.
    """

    log_rho: FloatArray
    u_grid_rad: FloatArray
    alt_grid_m: FloatArray
    start: datetime
    inclination_rad: float
    ltan_h: float
    model: str
    model_version: float
    profile_provenance: Mapping[str, Any] = field(default_factory=dict)
    notes: str = ""

    def __post_init__(self) -> None:
        for fname in ("log_rho", "u_grid_rad", "alt_grid_m"):
            arr = np.array(getattr(self, fname), dtype=np.float64, order="C", copy=True)
            arr.setflags(write=False)
            object.__setattr__(self, fname, arr)
        u, a, lr = self.u_grid_rad, self.alt_grid_m, self.log_rho
        if u.ndim != 1 or u.size < 3:
            raise InputError(f"u_grid_rad: shape {u.shape} must be (n_u,) with n_u >= 3")
        if a.ndim != 1 or a.size < 2:
            raise InputError(f"alt_grid_m: shape {a.shape} must be (n_alt,) with n_alt >= 2")
        if lr.ndim != 3 or lr.shape[1:] != (u.size, a.size) or lr.shape[0] < 1:
            raise InputError(f"log_rho: shape {lr.shape} must be (n_days >= 1, {u.size}, {a.size})")
        if not np.all(np.isfinite(lr)):
            raise InputError("log_rho: all values must be finite")
        _check_uniform_u(u)
        _check_uniform_alt(a)

    @property
    def n_days(self) -> int:
        return int(self.log_rho.shape[0])

    @property
    def du_rad(self) -> float:
        return TWO_PI / self.u_grid_rad.size

    @property
    def alt0_m(self) -> float:
        return float(self.alt_grid_m[0])

    @property
    def dalt_m(self) -> float:
        return float(self.alt_grid_m[1] - self.alt_grid_m[0])

    def provenance(self) -> dict[str, Any]:
        try:
            pymsis_version = metadata.version("pymsis")
        except metadata.PackageNotFoundError:  # pragma: no cover
            pymsis_version = "unknown"
        return {
            "model": self.model,
            "model_version": self.model_version,
            "pymsis": pymsis_version,
            "start": self.start.isoformat(),
            "n_days": self.n_days,
            "n_u": int(self.u_grid_rad.size),
            "alt_m": [self.alt0_m, float(self.alt_grid_m[-1])],
            "n_alt": int(self.alt_grid_m.size),
            "inclination_rad": self.inclination_rad,
            "ltan_h": self.ltan_h,
            "space_weather": dict(self.profile_provenance),
            "notes": self.notes,
        }

    def log_density(self, day: npt.ArrayLike, u_rad: npt.ArrayLike, alt_m: npt.ArrayLike) -> FloatArray:
        """Natural log of density at integer ``day``: linear in ``u`` (periodic) and in altitude."""
        d = np.asarray(day)
        if not np.issubdtype(d.dtype, np.integer):
            raise InputError(f"day: dtype {d.dtype} must be integer (day index 0..{self.n_days - 1})")
        if np.any((d < 0) | (d >= self.n_days)):
            bad = int(d.ravel()[np.argmax(((d < 0) | (d >= self.n_days)).ravel())])
            raise InputError(f"day = {bad} is outside the allowed range 0..{self.n_days - 1}")
        u = np.asarray(u_rad, dtype=np.float64)
        h = np.asarray(alt_m, dtype=np.float64)
        _check("u_rad", u, -1e6, 1e6, "rad")
        _check("alt_m", h, self.alt0_m, float(self.alt_grid_m[-1]), "m")
        d, u, h = np.broadcast_arrays(d, u, h)
        nu, na = self.u_grid_rad.size, self.alt_grid_m.size
        x = np.mod(u, TWO_PI) / self.du_rad
        k0f = np.floor(x)
        fu = x - k0f
        k0 = k0f.astype(np.int64) % nu
        k1 = (k0 + 1) % nu
        y = (h - self.alt0_m) / self.dalt_m
        j0 = np.clip(np.floor(y).astype(np.int64), 0, na - 2)
        fa = y - j0
        lr = self.log_rho

        def along_alt(k: npt.NDArray[np.int64]) -> FloatArray:
            v0 = lr[d, k, j0]
            out: FloatArray = v0 + fa * (lr[d, k, j0 + 1] - v0)
            return out

        return (1.0 - fu) * along_alt(k0) + fu * along_alt(k1)

    def density(self, day: npt.ArrayLike, u_rad: npt.ArrayLike, alt_m: npt.ArrayLike) -> FloatArray:
        """Density (kg/m^3) by :meth:`log_density`."""
        return np.exp(self.log_density(day, u_rad, alt_m))


def _check_uniform_u(u: FloatArray) -> None:
    n = u.size
    expected = TWO_PI * np.arange(n) / n
    if not np.allclose(u, expected, rtol=0.0, atol=_UNIFORM_RTOL * TWO_PI):
        raise InputError(f"u_grid_rad: must be uniform over [0, 2 pi): u_k = 2 pi k / {n} "
                         f"(got {u[0]:g}, {u[1]:g}, ..., {u[-1]:g}); use uniform_u_grid({n})")


def _check_uniform_alt(a: FloatArray) -> None:
    step = np.diff(a)
    uniform = np.allclose(step, step[0], rtol=_UNIFORM_RTOL, atol=0.0)
    if not np.all(np.isfinite(a)) or step[0] <= 0.0 or not uniform:
        raise InputError(f"alt_grid_m: must be increasing and uniform "
                         f"(got {a[0]:g}, {a[1]:g}, ..., {a[-1]:g} m)")
    lo, hi = ALT_RANGE_KM[0] * 1e3, ALT_RANGE_KM[1] * 1e3
    if a[0] < lo or a[-1] > hi:
        raise InputError(f"alt_grid_m = {a[0]:g}..{a[-1]:g} m is outside the allowed range {lo:g}..{hi:g} m")


def build_density_table(profile: SolarProfile, inclination_rad: float, ltan_h: float,
                        u_grid_rad: npt.ArrayLike, alt_grid_m: npt.ArrayLike,
                        version: float = 2.1) -> DensityTable:
    """NRLMSIS log-density along a sun-synchronous orbit, one day at a time, in ONE pymsis call.

    Geometry: the orbit plane keeps its local solar time (LTAN ``ltan_h``), so the point at argument
    of latitude ``u`` has latitude asin(sin i sin u) and local solar time
    LST = ltan_h + atan2(cos i sin u, cos u) * 24/(2 pi) (mod 24). Each day is evaluated at 12:00 UT,
    where longitude = 15 deg * (LST - 12): the dependence of density on longitude through UT within
    a day (MSIS UT/longitude terms, a few per cent) is neglected. The latitude is the geocentric
    latitude of the sub-satellite point, used as geodetic (difference < 0.2 deg); altitudes are
    heights above the WGS-84 ellipsoid.

    Indices per day d: pymsis' ``f107s`` = the previous day's F10.7 (``f107_sfu[d-1]``; for day 0,
    which has no previous day in the profile, ``f107_sfu[0]``), ``f107as`` = ``f107a_sfu[d]`` (centred
    81-day mean), daily Ap = mean of the day's eight 3-hourly ap values.
    """
    key = _version_key(version)
    if not (math.isfinite(inclination_rad) and 0.0 <= inclination_rad <= math.pi):
        raise InputError(f"inclination_rad = {inclination_rad!r} is outside the allowed range 0..pi")
    if not (math.isfinite(ltan_h) and 0.0 <= ltan_h <= 24.0):
        raise InputError(f"ltan_h = {ltan_h!r} is outside the allowed range 0..24 h")
    u = np.asarray(u_grid_rad, dtype=np.float64)
    alt = np.asarray(alt_grid_m, dtype=np.float64)
    if u.ndim != 1 or u.size < 3:
        raise InputError(f"u_grid_rad: shape {u.shape} must be (n_u,) with n_u >= 3")
    if alt.ndim != 1 or alt.size < 2:
        raise InputError(f"alt_grid_m: shape {alt.shape} must be (n_alt,) with n_alt >= 2")
    _check_uniform_u(u)
    _check_uniform_alt(alt)

    nd = profile.n_days
    lat, lst = sso_point(inclination_rad, ltan_h, u)
    lon = 15.0 * (lst - 12.0)
    t0 = np.datetime64(profile.start.astimezone(UTC).replace(tzinfo=None), "ms")
    dates = t0 + (np.arange(nd) * 86400_000 + 43200_000).astype("timedelta64[ms]")
    f107_prev = np.concatenate((profile.f107_sfu[:1], profile.f107_sfu[:-1]))
    shape = (nd, u.size, alt.size)
    rho = msis_density(
        dates[:, None, None], lat[None, :, None], lon[None, :, None], (alt / 1e3)[None, None, :],
        f107_prev[:, None, None], profile.f107a_sfu[:, None, None], profile.ap_daily_mean[:, None, None],
        version=key,
    )
    rho = np.broadcast_to(rho, shape)
    notes = ("12:00 UT per day (UT/longitude dependence within a day neglected); f107s = previous day's "
             "F10.7 (day 0 uses its own); f107a = centred 81-day mean; daily Ap = mean of 8 ap values")
    return DensityTable(log_rho=np.log(rho), u_grid_rad=u, alt_grid_m=alt, start=profile.start,
                        inclination_rad=float(inclination_rad), ltan_h=float(ltan_h),
                        model=MSIS_VERSIONS[key], model_version=key,
                        profile_provenance=profile.provenance(), notes=notes)


def day_centre_s(day: int) -> float:
    """Seconds from the table's ``start`` to the instant the table row ``day`` represents (12:00 UT)."""
    return (int(day) + 0.5) * 86400.0
