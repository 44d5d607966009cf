"""Local time of the descending node (LTDN) and inclination of a sun-synchronous orbit: value, secular
drift, and the ground-track offset an inclination offset makes away from the equator.

Methods
-------
* **Local time.** Mean local solar time of the descending node, from the *mean* Sun of the truth's own
  ephemeris (``models.ephemeris``, Montenbruck & Gill Eq 3.43: mean longitude λ̄ = 282.9400° + M, M =
  357.5256° + 35999.049° T, referred to the equinox of J2000 like every angle here). Newcomb's
  fictitious mean Sun moves along the equator with right ascension λ̄, so
  ``LTDN = 12 h + (Ω + π − λ̄)/(15°/h) (mod 24 h) = (Ω − λ̄)·12/π (mod 24 h)``. The *true* Sun differs by
  the equation of time (±16 min over a year, a geometry that no burn changes): a band on the local time
  is a band on the mean local time. ``models.truth.node_raan_for_local_time`` places its initial node
  with the true Sun, so its states start ``equation of time`` off the mean 10:30 (−3.4 min on 1 January).
* **Secular drift** (mean-element rates; Ω and i are Brouwer mean elements as ``models.reference``):
  ``L(t) = L0 + L1 t + L2 t²/2`` (hours), with

  - ``L1 = (Ω̇_J2(a, e, i) + Ω̇_ls − dλ̄/dt + ∂Ω̇/∂i · c)·12/π``: the J2 (+J2², J4) secular node rate of
    ``models.reference.secular_rates``, the luni-solar mean node rate, less the mean Sun's rate; ``c`` is
    the time mean of the long-period (annual, semi-annual, monthly) inclination terms measured from
    their value at the epoch: ``i(t) = i0 + c + (di/dt) t + periodic``, and the node integrates the
    constant ``c`` into a linear LTDN term (CBERS from 1 January 2001: c = −0.0011°, −0.18 min a year);
  - ``L2 = (∂Ω̇/∂i · di/dt + ∂Ω̇/∂a · da/dt)·12/π``: the node-rate error J2 makes of the inclination the
    Sun and Moon change (di/dt) and of a decaying semi-major axis (da/dt; zero on average for a
    ground-track-maintained orbit whose mean a stays on the reference);
  - ``∂Ω̇/∂i = −Ω̇ tan i`` and ``∂Ω̇/∂a = −(7/2) Ω̇/a`` to first order in J2 (Vallado Eq 9-41);
    here by central differences of the same second-order rates the reference design solves.

  The luni-solar rates are the Gauss equations ``di/dt = r cos u a_N/h``, ``dΩ/dt = r sin u a_N/(h sin
  i)`` averaged over 24 points of the circular orbit (``models.mean_elements``, with the truth's own
  third-body acceleration and analytic Sun and Moon), then over a time span (default one year,
  sampled every 6 h) along which the node follows the mean Sun (local time held): the annual and
  semi-annual solar terms and the monthly lunar ones average out; the lunar 18.6-year term is held at
  the span's value. The solar di/dt depends on the local time (≈ 1 %/min near 10:30): a law averages it
  over its own cycle at the cycle's mean local time (``hold_ltdn_h``).
* **Ground-track offset at a latitude.** A point of latitude φ on a pass lies, from that pass's node,
  at argument of latitude u (sin φ = sin i sin u) and right ascension α = atan2(cos i sin u, cos u),
  reached u/ν of a turn of the Earth (relative to the orbit plane) later, ν = N + P/Q. Its Earth-fixed
  longitude from the node is ``λ(φ) = α − u/ν``. A node offset δΩ and an along-track lead δu move every
  latitude east by ``δΩ + δu/ν`` (Galski's D at the equator); an inclination offset δi at a fixed node
  adds ``(∂λ/∂i)_φ δi``, which is zero at the equator. East-west distance: ``R cos φ · δλ``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime, timedelta

import numpy as np
import numpy.typing as npt

from models import forces as F
from models.constants import J2, MU_EARTH, R_EARTH
from models.drift import drift_rate_change_per_delta_a
from models.elements import NonSingular
from models.errors import InputError
from models.mean_elements import N_AVG, _averaged_perturbations
from models.propagator import TruthPropagator, julian_date
from models.reference import ReferenceOrbit, secular_rates
from models.timescale import tt_minus_utc_s

FloatArray = npt.NDArray[np.float64]

_DEG = math.pi / 180.0
HOURS_PER_RAD = 12.0 / math.pi  # h of local time per radian of right ascension
MINUTES_PER_RAD = 720.0 / math.pi
# rad/s: rate of the mean Sun's longitude of models.ephemeris (35999.049°/Julian century)
MEAN_SUN_RATE = 35999.049 * _DEG / (36525.0 * 86400.0)
_MEAN_SUN_L0_RAD = (282.9400 + 357.5256) * _DEG  # at J2000.0 (TT)
_SECONDS_PER_YEAR = 365.25 * 86400.0


def mean_sun_right_ascension_rad(jd_tt: float | FloatArray) -> float | FloatArray:
    """Right ascension of the fictitious mean Sun = mean longitude of ``models.ephemeris``' Sun (EME2000)."""
    t = (np.asarray(jd_tt, dtype=float) - 2451545.0) * 86400.0
    out = (_MEAN_SUN_L0_RAD + MEAN_SUN_RATE * t) % (2.0 * math.pi)
    return float(out) if np.ndim(out) == 0 else np.asarray(out)


def jd_tt(epoch: datetime) -> float:
    """Julian date on TT of a UTC epoch (as the truth propagator reads its Sun)."""
    return julian_date(epoch) + tt_minus_utc_s(epoch) / 86400.0


def ltdn_h(raan_rad: float | FloatArray, jd_tt_days: float | FloatArray) -> float | FloatArray:
    """Mean local solar time (h, 0..24) of the descending node of an orbit of right ascension of the
    ascending node ``raan_rad`` (EME2000) at ``jd_tt_days``."""
    out = ((np.asarray(raan_rad) - np.asarray(mean_sun_right_ascension_rad(jd_tt_days))) * HOURS_PER_RAD) % 24.0
    return float(out) if np.ndim(out) == 0 else np.asarray(out)


def ltdn_of_state_h(mean: NonSingular, epoch: datetime) -> float:
    """Mean LTDN (h) of a mean-element state at its UTC epoch."""
    return float(ltdn_h(mean.raan_rad, jd_tt(epoch)))


def local_time_offset_min(ltdn_hours: float | FloatArray, nominal_h: float) -> float | FloatArray:
    """Signed LTDN minus nominal, in minutes, wrapped to ±12 h."""
    d = (np.asarray(ltdn_hours) - nominal_h + 12.0) % 24.0 - 12.0
    out = d * 60.0
    return float(out) if np.ndim(out) == 0 else np.asarray(out)


# --- J2 node-rate sensitivities ----------------------------------------------------------------------


@dataclass(frozen=True)
class NodeRateSensitivity:
    """Ω̇ and its partial derivatives at a mean (a, e, i) (second-order rates, central differences)."""

    raan_dot: float  # rad/s
    d_raan_dot_d_i: float  # rad/s per rad
    d_raan_dot_d_a: float  # rad/s per m
    d_u_dot_d_i: float = 0.0  # rad/s per rad: the mean argument of latitude's rate (J2 moves it with i too)

    def node_rate_error(self, delta_i_rad: float = 0.0, delta_a_m: float = 0.0) -> float:
        """Ω̇ change (rad/s) J2 makes of an inclination offset and a semi-major-axis offset (linear)."""
        return self.d_raan_dot_d_i * delta_i_rad + self.d_raan_dot_d_a * delta_a_m

    def ltdn_rate_error_min_per_day(self, delta_i_rad: float = 0.0, delta_a_m: float = 0.0) -> float:
        return self.node_rate_error(delta_i_rad, delta_a_m) * MINUTES_PER_RAD * 86400.0


def node_rate_sensitivity(a_m: float, e: float, i_rad: float) -> NodeRateSensitivity:
    _check_orbit(a_m, e, i_rad)
    hi, ha = 1e-6, 1.0
    r0 = secular_rates(a_m, e, i_rad).raan_dot
    di = (secular_rates(a_m, e, i_rad + hi).raan_dot - secular_rates(a_m, e, i_rad - hi).raan_dot) / (2 * hi)
    da = (secular_rates(a_m + ha, e, i_rad).raan_dot - secular_rates(a_m - ha, e, i_rad).raan_dot) / (2 * ha)
    du = (secular_rates(a_m, e, i_rad + hi).u_dot - secular_rates(a_m, e, i_rad - hi).u_dot) / (2 * hi)
    return NodeRateSensitivity(r0, di, da, du)


def drift_rate_change_per_rad(ref: ReferenceOrbit, e: float = 0.0, at_node: bool = True) -> float:
    """∂Ḋ/∂i (m/s per rad): the change of Galski's equator drift rate a plane change makes (docs/ltdn.md §6).

    D = R (δΩ + δu/ν) (Galski Eq 1) with δΩ̇ and δu̇ from the J2 (+J2², J4) secular rates of
    ``models.reference.secular_rates`` (u̇ = ω̇ + Ṁ: ω̇ ∝ 4 − 5 sin²i, Ṁ − n ∝ 2 − 3 sin²i), so
    ``∂Ḋ/∂i = R (∂Ω̇/∂i + ∂u̇/∂i / ν)``. With ``at_node`` the burn is a rotation of the velocity at a node (the
    osculating a unchanged): the mean a then moves by the J2 short-period term, ``Δā = −(3 J2 R²/ā) sin i cos i Δi``
    (a − ā = (3 J2 R²/(2ā)) sin²i cos 2u, Kozai 1959), which moves Ḋ by ``∂Ḋ/∂a Δā`` (inverse of Galski Eq 13).
    CBERS: 9.20 (m/s)/rad from the rates (u̇'s share +8.3 %), 8.94 with the node's mean-a term (−2.9 %): 13.5 km/day
    per degree. Checked against the Cowell truth to 0.2 % (tests/analytics/test_ltdn_coupling.py)."""
    s = node_rate_sensitivity(ref.a_m, e, ref.i_rad)
    out = R_EARTH * (s.d_raan_dot_d_i + s.d_u_dot_d_i / ref.revs_per_day)
    if at_node:
        da = -3.0 * J2 * R_EARTH**2 / ref.a_m * math.sin(ref.i_rad) * math.cos(ref.i_rad)
        out += drift_rate_change_per_delta_a(ref) * da
    return float(out)


def _check_orbit(a_m: float, e: float, i_rad: float) -> None:
    if not (math.isfinite(a_m) and R_EARTH + 100e3 < a_m < 1.0e8):
        raise InputError(f"a_m: {a_m} m is outside ({R_EARTH + 100e3:.0f}, 1e8) m")
    if not (math.isfinite(e) and 0.0 <= e < 0.1):
        raise InputError(f"e: {e} is outside [0, 0.1) (near-circular orbits)")
    if not (math.isfinite(i_rad) and 0.01 < i_rad < math.pi - 0.01):
        raise InputError(f"i_rad: {i_rad} rad is outside (0.01, pi - 0.01)")


# --- luni-solar mean rates -----------------------------------------------------------------------------


@dataclass(frozen=True)
class LuniSolarRates:
    """Time means of the orbit-averaged luni-solar di/dt and dΩ/dt over [t0, t0 + span] (rad/s)."""

    i_dot: float
    raan_dot: float
    span_s: float
    samples: int
    i_offset_rad: float  # time mean over the span of the long-period inclination terms, from their value at t0
    times_s: FloatArray  # sample times from t0 (s)
    i_dot_samples: FloatArray  # orbit-averaged di/dt at the samples (rad/s)
    raan_dot_samples: FloatArray  # orbit-averaged luni-solar dΩ/dt at the samples (rad/s)


def luni_solar_rates(prop: TruthPropagator, mean: NonSingular, t0_s: float = 0.0,
                     span_s: float = _SECONDS_PER_YEAR, step_s: float = 21600.0,
                     hold_ltdn_h: float | None = None) -> LuniSolarRates:
    """Mean luni-solar di/dt and dΩ/dt of the orbit ``mean`` (at ``t0_s`` s after ``prop.epoch``) with the
    truth's Sun, Moon and third-body acceleration; the node follows the mean Sun over the span (its local time
    held at the epoch's, or at ``hold_ltdn_h``), as a sun-synchronous node kept in a local-time band does.
    The solar di/dt depends on the local time (about 1 % per minute near 10:30): a law should hold it at
    the mean local time of its cycle.

    The truth's force switch is ignored here (the rates are those of the Sun and Moon whether or not the
    truth includes them); drag is switched off in the averaging."""
    if not (math.isfinite(span_s) and 0.0 < span_s <= 20 * _SECONDS_PER_YEAR):
        raise InputError(f"span_s: {span_s} s is outside (0, 20 years]")
    if not (math.isfinite(step_s) and 60.0 <= step_s <= span_s):
        raise InputError(f"step_s: {step_s} s is outside [60 s, span_s]")
    _check_orbit(mean.a_m, math.hypot(mean.ex, mean.ey), mean.i_rad)
    p = prop.params.copy()
    p[F.P_THIRD] = 1.0
    p[F.P_DRAG] = F.DRAG_NONE
    raan_dot = MEAN_SUN_RATE  # the node follows the mean Sun: the local time is held (a ±B band moves it little)
    n = max(2, int(round(span_s / step_s)) + 1)
    times = np.linspace(0.0, span_s, n)
    dr = np.zeros(N_AVG)
    x = mean.as_array().astype(float)
    raan0 = mean.raan_rad
    if hold_ltdn_h is not None:
        if not (math.isfinite(hold_ltdn_h) and 0.0 <= hold_ltdn_h < 24.0):
            raise InputError(f"hold_ltdn_h: {hold_ltdn_h} h is outside [0, 24)")
        jd0 = jd_tt(prop.epoch) + t0_s / 86400.0
        raan0 = float(mean_sun_right_ascension_rad(jd0)) + hold_ltdn_h / HOURS_PER_RAD
    di = np.empty(n)
    dO = np.empty(n)
    for k, t in enumerate(times):
        x[4] = raan0 + raan_dot * t
        out = _averaged_perturbations(t0_s + t, x, p, prop.density.logrho, prop.density.expo, dr, mean.ex, mean.ey)
        di[k], dO[k] = out[1], out[2]
    # trapezoid time means
    w = np.full(n, 1.0)
    w[0] = w[-1] = 0.5
    w /= w.sum()
    i_dot = float(w @ di)
    # long-period part of i(t) - i0 - i_dot t, and its time mean (a constant inclination offset that the
    # node integrates into a linear LTDN term)
    steps = 0.5 * (di[1:] + di[:-1] - 2.0 * i_dot) * np.diff(times)
    periodic = np.concatenate(([0.0], np.cumsum(steps)))
    return LuniSolarRates(i_dot, float(w @ dO), span_s, n, float(w @ periodic), times, di, dO)


# --- the local-time parabola ---------------------------------------------------------------------------


@dataclass(frozen=True)
class LtdnDrift:
    """``L(t) = L0 + L1 t + L2 t²/2`` (h, h/s, h/s²) of a mean-element state, and the inclination drift."""

    epoch: datetime
    ltdn0_h: float
    l1_h_per_s: float
    l2_h_per_s2: float
    i0_rad: float
    i_dot_rad_per_s: float
    a_dot_mps: float
    sensitivity: NodeRateSensitivity
    luni_solar: LuniSolarRates

    def ltdn_h(self, t_s: float | FloatArray) -> float | FloatArray:
        t = np.asarray(t_s, dtype=float)
        out = (self.ltdn0_h + self.l1_h_per_s * t + 0.5 * self.l2_h_per_s2 * t * t) % 24.0
        return float(out) if np.ndim(out) == 0 else np.asarray(out)

    def ltdn_change_min(self, t_s: float | FloatArray) -> float | FloatArray:
        """L(t) − L0 in minutes (not wrapped)."""
        t = np.asarray(t_s, dtype=float)
        out = 60.0 * (self.l1_h_per_s * t + 0.5 * self.l2_h_per_s2 * t * t)
        return float(out) if np.ndim(out) == 0 else np.asarray(out)

    @property
    def l1_min_per_day(self) -> float:
        return self.l1_h_per_s * 60.0 * 86400.0

    @property
    def l2_min_per_day2(self) -> float:
        return self.l2_h_per_s2 * 60.0 * 86400.0**2

    @property
    def i_dot_deg_per_year(self) -> float:
        return math.degrees(self.i_dot_rad_per_s) * _SECONDS_PER_YEAR

    @property
    def ltdn_gain_min_per_day_per_rad(self) -> float:
        """dL1/dδi: LTDN rate (min/day) per radian of inclination offset (k of docs/ltdn.md)."""
        return self.sensitivity.d_raan_dot_d_i * MINUTES_PER_RAD * 86400.0

    def to_dict(self) -> dict[str, float | str]:
        return {
            "epoch": self.epoch.isoformat(),
            "ltdn_h": float(self.ltdn0_h),
            "ltdn_rate_min_per_day": float(self.l1_min_per_day),
            "ltdn_acceleration_min_per_day2": float(self.l2_min_per_day2),
            "inclination_deg": math.degrees(self.i0_rad),
            "inclination_rate_deg_per_year": float(self.i_dot_deg_per_year),
            "inclination_long_period_offset_deg": math.degrees(self.luni_solar.i_offset_rad),
            "luni_solar_node_rate_deg_per_year": math.degrees(self.luni_solar.raan_dot) * _SECONDS_PER_YEAR,
            "d_raan_dot_d_i_deg_per_day_per_deg": float(self.sensitivity.d_raan_dot_d_i) * 86400.0,
            "semi_major_axis_rate_m_per_day": self.a_dot_mps * 86400.0,
        }


def ltdn_drift(prop: TruthPropagator, mean: NonSingular, t0_s: float = 0.0, a_dot_mps: float = 0.0,
               span_s: float = _SECONDS_PER_YEAR, hold_ltdn_h: float | None = None) -> LtdnDrift:
    """The local-time parabola of the mean state ``mean`` at ``t0_s`` s after ``prop.epoch`` (see the
    module): J2 from ``models.reference.secular_rates``, the Sun and Moon of the truth, ``a_dot_mps`` the
    mean semi-major-axis rate to carry (0 for a ground-track-maintained orbit); the luni-solar rates are averaged
    over ``span_s`` with the local time held at ``hold_ltdn_h`` (default the state's)."""
    if not math.isfinite(a_dot_mps) or abs(a_dot_mps) > 1.0:
        raise InputError(f"a_dot_mps: {a_dot_mps} m/s is outside [-1, 1] m/s")
    e = math.hypot(mean.ex, mean.ey)
    sens = node_rate_sensitivity(mean.a_m, e, mean.i_rad)
    ls = luni_solar_rates(prop, mean, t0_s, span_s, hold_ltdn_h=hold_ltdn_h)
    jd = jd_tt(prop.epoch) + t0_s / 86400.0
    l1 = (sens.raan_dot + ls.raan_dot - MEAN_SUN_RATE + sens.d_raan_dot_d_i * ls.i_offset_rad) * HOURS_PER_RAD
    l2 = (sens.d_raan_dot_d_i * ls.i_dot + sens.d_raan_dot_d_a * a_dot_mps) * HOURS_PER_RAD
    return LtdnDrift(prop.epoch + timedelta(seconds=t0_s), float(ltdn_h(mean.raan_rad, jd)), l1, l2, mean.i_rad,
                     ls.i_dot, a_dot_mps, sens, ls)


def sun_synchronous_inclination_offset_rad(drift: LtdnDrift) -> float:
    """δi (rad) that cancels L1 (the inclination bias at which the LTDN rate is momentarily zero)."""
    return -drift.l1_h_per_s / HOURS_PER_RAD / drift.sensitivity.d_raan_dot_d_i


# --- ground-track offset at a latitude ---------------------------------------------------------------


def max_latitude_rad(i_rad: float) -> float:
    """Highest latitude of the ground track (rad)."""
    return math.pi / 2 - abs(math.pi / 2 - i_rad)


def _pass_u(lat_rad: float, i_rad: float, descending: bool) -> float:
    s = math.sin(lat_rad) / math.sin(i_rad)
    c = math.sqrt(max(0.0, 1.0 - s * s))
    if descending:  # u in (pi/2, 3pi/2), measured from the ascending node
        return math.atan2(s, -c) % (2 * math.pi)
    return math.atan2(s, c)


def track_longitude_from_node_rad(lat_rad: float, i_rad: float, revs_per_day: float, descending: bool = True) -> float:
    """Earth-fixed longitude (rad, east +) of the pass's point at latitude ``lat_rad`` minus that of the pass's
    node (the descending node for ``descending``): λ = α − u/ν with sin φ = sin i sin u (the module)."""
    _check_latitude(lat_rad, i_rad)
    u = _pass_u(lat_rad, i_rad, descending)
    u_node = math.pi if descending else 0.0
    alpha = math.atan2(math.cos(i_rad) * math.sin(u), math.cos(u))
    d_alpha = (alpha - u_node + math.pi) % (2 * math.pi) - math.pi
    return d_alpha - (u - u_node) / revs_per_day


def _check_latitude(lat_rad: float, i_rad: float) -> None:
    lim = max_latitude_rad(i_rad) - 0.5 * _DEG
    if not (math.isfinite(lat_rad) and abs(lat_rad) <= lim):
        raise InputError(f"latitude: {math.degrees(lat_rad):.3f}° is outside ±{math.degrees(lim):.3f}° (0.5° inside "
                         f"the track's highest latitude {math.degrees(max_latitude_rad(i_rad)):.3f}°)")


def d_longitude_d_inclination(lat_rad: float, i_rad: float, revs_per_day: float, descending: bool = True) -> float:
    """(∂λ/∂i) at fixed latitude and node (rad per rad), analytic: with sin φ = sin i sin u,
    ∂u/∂i = −tan u cot i; tan α = cos i tan u gives ∂α/∂i = cos²α (−sin i tan u + cos i sec²u ∂u/∂i)."""
    _check_latitude(lat_rad, i_rad)
    u = _pass_u(lat_rad, i_rad, descending)
    ci, si = math.cos(i_rad), math.sin(i_rad)
    cu, su = math.cos(u), math.sin(u)
    du = -su * ci / (si * cu)
    # α = atan2(ci su, cu): dα = (cu d(ci su) − ci su d(cu)) / (cu² + ci² su²)
    den = cu * cu + ci * ci * su * su
    dalpha = (cu * (-si * su + ci * cu * du) - ci * su * (-su * du)) / den
    return dalpha - du / revs_per_day


def ground_track_offset_m(lat_rad: float, ref: ReferenceOrbit, delta_raan_rad: float = 0.0,
                          delta_u_rad: float = 0.0, delta_i_rad: float = 0.0, descending: bool = True) -> float:
    """East-west offset (m, east +) of the ground track at latitude ``lat_rad`` of a mean orbit offset from the
    reference by δΩ, δu (lead) and δi: R cos φ [δΩ + δu/ν + (∂λ/∂i)_φ δi] (linear; the module)."""
    nu = ref.revs_per_day
    k = d_longitude_d_inclination(lat_rad, ref.i_rad, nu, descending)
    return R_EARTH * math.cos(lat_rad) * (delta_raan_rad + delta_u_rad / nu + k * delta_i_rad)


def band_offset_m(lat_max_rad: float, ref: ReferenceOrbit, delta_raan_rad: float = 0.0, delta_u_rad: float = 0.0,
                  delta_i_rad: float = 0.0, n: int = 91) -> tuple[float, float]:
    """Largest |east-west offset| (m) over latitudes |φ| ≤ ``lat_max_rad`` on both passes, and its latitude (rad)."""
    _check_latitude(lat_max_rad, ref.i_rad)
    best, where = -1.0, 0.0
    for lat in np.linspace(-lat_max_rad, lat_max_rad, n):
        for desc in (True, False):
            v = abs(ground_track_offset_m(float(lat), ref, delta_raan_rad, delta_u_rad, delta_i_rad, desc))
            if v > best:
                best, where = v, float(lat)
    return best, where


def inclination_rate_deg_per_year(i_dot_rad_per_s: float) -> float:
    return math.degrees(i_dot_rad_per_s) * _SECONDS_PER_YEAR


def orbital_speed_mps(a_m: float) -> float:
    return math.sqrt(MU_EARTH / a_m)


def integrated_ltdn_change_min(drift: LtdnDrift, t_s: float | FloatArray) -> FloatArray:
    """L(t) − L0 (min) from the sampled mean-element rates themselves (not the parabola): i(t) integrated from
    the orbit-averaged luni-solar di/dt, the node from Ω̇_J2 + ∂Ω̇/∂i (i − i0) + the luni-solar dΩ/dt, within
    the span the rates were sampled over."""
    ls = drift.luni_solar
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    if np.any(t < 0) or np.any(t > ls.times_s[-1] * (1 + 1e-12)):
        raise InputError(f"t_s: outside the sampled span [0, {ls.times_s[-1]:.0f}] s")
    dt = np.diff(ls.times_s)
    di = np.concatenate(([0.0], np.cumsum(0.5 * (ls.i_dot_samples[1:] + ls.i_dot_samples[:-1]) * dt)))
    s = drift.sensitivity
    rate = s.raan_dot - MEAN_SUN_RATE + ls.raan_dot_samples + s.d_raan_dot_d_i * di + s.d_raan_dot_d_a * (
        drift.a_dot_mps * ls.times_s)
    node = np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)))
    return np.asarray(np.interp(t, ls.times_s, node) * MINUTES_PER_RAD)


def periodic_ltdn_excursion_min(drift: LtdnDrift) -> tuple[float, float]:
    """Smallest and largest LTDN departure (min) from the parabola of the long-period terms it averages out
    over its span: the node integrates the sampled luni-solar dΩ/dt less its mean and ∂Ω̇/∂i times the long-period
    inclination less its mean offset c (both integrals vanish over the span by construction). A schedule that
    burns at the parabola's boundary sees the truth's LTDN up to these amounts beyond it."""
    ls = drift.luni_solar
    dt = np.diff(ls.times_s)

    def cum(x: FloatArray) -> FloatArray:
        return np.concatenate(([0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * dt)))

    i_per = cum(ls.i_dot_samples - ls.i_dot) - ls.i_offset_rad
    node = cum(ls.raan_dot_samples - ls.raan_dot) + drift.sensitivity.d_raan_dot_d_i * cum(i_per)
    m = node * MINUTES_PER_RAD
    return float(m.min()), float(m.max())
