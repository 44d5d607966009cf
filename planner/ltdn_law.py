"""Dead-band laws for the local time of the descending node (LTDN) of a sun-synchronous orbit: Kuga,
Lopes & Rao's (ISTS 1996) optimal and conservative laws (Eqs 9-20) carried over from the ground-track
parabola to the local-time parabola, and the out-of-plane burn that realises them.

Methods (derivation step by step in ``docs/ltdn.md``)
-----------------------------------------------------
* **Parabola.** ``ℓ(t) = LTDN − nominal`` (minutes) follows ``ℓ = ℓ0 + ℓ1 t + ℓ2 t²/2``
  (``models.ltdn.LtdnDrift``): ``ℓ1 = k δi`` with ``δi`` the inclination above the one that holds the
  LTDN still (``i_ss``) and ``k = ∂Ω̇/∂i · 720/π`` min/s per rad (> 0 for a retrograde SSO),
  ``ℓ2 = k di/dt`` the luni-solar drift. This is Kuga's Eq 7 with ``K δa0 → k δi0``, ``K ȧ → k i̇``.
* **Optimal** (Kuga Eqs 9-12). Band ``|ℓ| ≤ B``, full width ``2B`` (Kuga's ΔL). A burn at the boundary
  the curvature drives towards (``ℓ0 = B sgn(ℓ2)``: for ``ℓ2 < 0`` the lower one) sets ``δi0`` so the
  apex ``ℓ1²/(2|ℓ2|)`` reaches the opposite boundary: ``δi0 = sgn(−i̇)·2 sqrt(B |i̇| / k)``
  (Eq 11: ``δa0 = sqrt(−2ȧΔL/K)`` with ΔL = 2B); the apex comes at ``t* = |δi0/i̇|`` (Eq 9) and the
  LTDN returns to the starting boundary at ``Δt = 2|δi0/i̇| = 4 sqrt(B/(k|i̇|))`` (Eq 12). Each burn
  changes the inclination by ``2δi0 = |i̇| Δt``: the yearly Δi (and ΔV) is the drift's, whatever B.
* **Conservative** (Kuga Eqs 13-20, with Eq 20 as re-derived in ``planner.kuga``). ``|i̇|`` known to
  ``±ξ`` (``|i̇_eff| ∈ [(1−ξ)|i̇|, (1+ξ)|i̇|]``) and the realised bias to ``±ε`` rad: the bias
  ``δi_c = sqrt(1−ξ) δi0 − ε`` keeps the apex inside for every realisation; the cycle lies in
  ``[Δt (sqrt(1−ξ) − 2ε/δi0)/(1+ξ), Δt/sqrt(1−ξ)]``. ``degenerate`` when ``sqrt(1−ξ) δi0 < 2ε``.
* **Burn.** At a node an out-of-plane impulse turns the orbit plane about the line of nodes: the
  inclination changes by Δi and the node does not move (Gauss: ``di/dt = r cos u a_N/h``, ``dΩ/dt ∝ sin u``).
  ``ΔV = 2 V sin(Δi/2)`` (Vallado Eq 6-23, circular orbit); normal component ``+ΔV`` at the ascending
  node raises i, at the descending node lowers it. A finite burn of duration ``τ`` centred on the node
  (thrust ``F``, mass flow ``F/(g0 Isp)``) sweeps an arc ``θ = n τ`` and delivers ``sinc(θ/2)`` of its
  ΔV as Δi (the cos u weighting averaged over the arc), so the commanded ΔV is ``ΔV_imp / sinc(θ/2)``,
  solved by fixed-point iteration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from models.constants import J2, MU_EARTH, R_EARTH
from models.errors import InputError
from models.ltdn import MINUTES_PER_RAD, LtdnDrift
from models.satellite import Satellite, burn_duration_s, propellant_for_dv
from planner.validation import real as _real

__all__ = [
    "ConservativeLtdnLaw",
    "OptimalLtdnLaw",
    "OutOfPlaneBurn",
    "conservative",
    "conservative_from_drift",
    "optimal",
    "optimal_from_drift",
    "node_burn_mean_a_change_per_rad",
    "out_of_plane_burn",
    "rotation_tangential_mps",
]

DAY = 86400.0
_MAX_HALF_BAND_MIN = 120.0  # min: beyond ±2 h the linearised node-rate model is meaningless
_MAX_I_DOT = 1e-8  # rad/s (18°/year): far beyond any luni-solar drift
_MAX_EPS_RAD = math.radians(1.0)


def _check_band(half_band_min: object) -> float:
    b = _real("ltdn_band_min", half_band_min)
    if not (0.0 < b <= _MAX_HALF_BAND_MIN):
        raise InputError(f"ltdn_band_min = {b!r} min is outside the allowed range (0, {_MAX_HALF_BAND_MIN}] min "
                         "(half-width of the LTDN band)")
    return b


def _check_i_dot(i_dot: object) -> float:
    x = _real("i_dot_rad_per_s", i_dot)
    if not (0.0 < abs(x) <= _MAX_I_DOT):
        raise InputError(f"i_dot_rad_per_s = {x!r} rad/s is outside 0 < |i_dot| <= {_MAX_I_DOT} rad/s "
                         "(a drifting inclination)")
    return x


def _check_gain(gain: object) -> float:
    k = _real("gain_min_per_s_per_rad", gain)
    if not (0.0 < abs(k) < 1.0):
        raise InputError(f"gain_min_per_s_per_rad = {k!r} is outside 0 < |k| < 1 min/s per rad")
    return k


@dataclass(frozen=True)
class OptimalLtdnLaw:
    """``bias_rad`` δi0 (signed: the inclination above i_ss to leave after the burn), ``interval_s`` Δt,
    ``peak_time_s`` t*, ``delta_i_per_burn_rad`` = 2 δi0 (signed: the burn's Δi), ``start_offset_min`` the
    boundary the cycle starts and ends on (−B for ℓ2 < 0), the parabola's ``l1``/``l2`` at the burn."""

    bias_rad: float
    interval_s: float
    peak_time_s: float
    delta_i_per_burn_rad: float
    start_offset_min: float
    half_band_min: float
    i_dot_rad_per_s: float
    gain_min_per_s_per_rad: float

    @property
    def l1_min_per_s(self) -> float:
        return self.gain_min_per_s_per_rad * self.bias_rad

    @property
    def l2_min_per_s2(self) -> float:
        return self.gain_min_per_s_per_rad * self.i_dot_rad_per_s

    def offset_min(self, t_s: float) -> float:
        """ℓ(t) of the nominal cycle (min)."""
        return self.start_offset_min + self.l1_min_per_s * t_s + 0.5 * self.l2_min_per_s2 * t_s * t_s

    def to_dict(self) -> dict[str, Any]:
        return {"strategy": "optimal", "bias_deg": math.degrees(self.bias_rad),
                "interval_days": self.interval_s / DAY, "peak_time_days": self.peak_time_s / DAY,
                "delta_i_per_burn_deg": math.degrees(self.delta_i_per_burn_rad),
                "start_offset_min": self.start_offset_min, "half_band_min": self.half_band_min,
                "inclination_rate_deg_per_year": math.degrees(self.i_dot_rad_per_s) * 365.25 * DAY}


def optimal(i_dot_rad_per_s: float, gain_min_per_s_per_rad: float, half_band_min: float) -> OptimalLtdnLaw:
    """Kuga Eqs 9-12 on the local-time parabola (the module; docs/ltdn.md steps 1-4)."""
    idot = _check_i_dot(i_dot_rad_per_s)
    k = _check_gain(gain_min_per_s_per_rad)
    b = _check_band(half_band_min)
    l2 = k * idot
    # Eq 11 with ΔL = 2B: K δa0 -> k δi0, |K ȧ| -> |l2|: (k δi0)² / (2|l2|) = 2B
    l1 = math.copysign(2.0 * math.sqrt(b * abs(l2)), -l2)
    bias = l1 / k
    t_star = abs(l1 / l2)  # Eq 9
    return OptimalLtdnLaw(bias_rad=bias, interval_s=2.0 * t_star, peak_time_s=t_star,
                          delta_i_per_burn_rad=2.0 * bias, start_offset_min=math.copysign(b, l2), half_band_min=b,
                          i_dot_rad_per_s=idot, gain_min_per_s_per_rad=k)


def optimal_from_drift(drift: LtdnDrift, half_band_min: float) -> OptimalLtdnLaw:
    """The optimal law with the drift's i̇ and k (models.ltdn)."""
    return optimal(drift.i_dot_rad_per_s, drift.sensitivity.d_raan_dot_d_i * MINUTES_PER_RAD, half_band_min)


@dataclass(frozen=True)
class ConservativeLtdnLaw:
    """Kuga Eqs 13-20 on the LTDN: ``bias_rad`` δi_c, the guaranteed cycle bounds and the nominal one."""

    bias_rad: float
    min_interval_s: float
    max_interval_s: float
    nominal_interval_s: float
    optimal: OptimalLtdnLaw
    xi: float
    epsilon_rad: float
    degenerate: bool

    @property
    def delta_i_per_burn_rad(self) -> float:
        """Nominal Δi of a burn: from −δi_c (end of a cycle) back to +δi_c."""
        return 2.0 * self.bias_rad

    def to_dict(self) -> dict[str, Any]:
        return {"strategy": "conservative", "bias_deg": math.degrees(self.bias_rad),
                "min_interval_days": self.min_interval_s / DAY, "max_interval_days": self.max_interval_s / DAY,
                "nominal_interval_days": self.nominal_interval_s / DAY, "xi": self.xi,
                "epsilon_deg": math.degrees(self.epsilon_rad), "degenerate": self.degenerate,
                "optimal": self.optimal.to_dict()}


def conservative(i_dot_rad_per_s: float, gain_min_per_s_per_rad: float, half_band_min: float, xi: float,
                 epsilon_rad: float = 0.0) -> ConservativeLtdnLaw:
    """Kuga Eqs 13-20 on the local-time parabola (docs/ltdn.md step 5): bias ``sqrt(1−ξ) δi0 − ε``."""
    opt = optimal(i_dot_rad_per_s, gain_min_per_s_per_rad, half_band_min)
    x = _real("xi", xi)
    if not (0.0 <= x < 1.0):
        raise InputError(f"xi = {x!r} is outside the allowed range [0, 1) (relative accuracy of the LTDN drift)")
    eps = _real("epsilon_rad", epsilon_rad)
    if not (0.0 <= eps <= _MAX_EPS_RAD):
        raise InputError(f"epsilon_rad = {eps!r} rad is outside [0, {_MAX_EPS_RAD:.4f}] rad (inclination accuracy)")
    d0 = abs(opt.bias_rad)
    rate = abs(opt.i_dot_rad_per_s)
    sq = math.sqrt(1.0 - x)
    dc = sq * d0 - eps
    degenerate = d0 * sq < 2.0 * eps
    return ConservativeLtdnLaw(
        bias_rad=math.copysign(dc, opt.bias_rad),
        min_interval_s=max(0.0, 2.0 * (dc - eps) / (rate * (1.0 + x))),
        max_interval_s=opt.interval_s / sq,
        nominal_interval_s=max(0.0, 2.0 * dc / rate),
        optimal=opt, xi=x, epsilon_rad=eps, degenerate=degenerate)


def conservative_from_drift(drift: LtdnDrift, half_band_min: float, xi: float,
                            epsilon_rad: float = 0.0) -> ConservativeLtdnLaw:
    return conservative(drift.i_dot_rad_per_s, drift.sensitivity.d_raan_dot_d_i * MINUTES_PER_RAD, half_band_min,
                        xi, epsilon_rad)


# --- the out-of-plane burn -----------------------------------------------------------------------------


@dataclass(frozen=True)
class OutOfPlaneBurn:
    """An inclination change at a node: ``dv_mps`` commanded (finite-burn loss included), ``dv_impulsive_mps``
    = 2 V sin(|Δi|/2), ``dv_normal_mps`` the signed normal component (RTN N) at ``node``, the thruster's
    ``duration_s``, the ``arc_rad`` it sweeps and the propellant."""

    delta_i_rad: float
    node: Literal["ascending", "descending"]
    u_rad: float
    dv_impulsive_mps: float
    dv_mps: float
    dv_normal_mps: float
    duration_s: float
    arc_rad: float
    propellant_kg: float

    def to_dict(self) -> dict[str, Any]:
        return {"delta_i_deg": math.degrees(self.delta_i_rad), "node": self.node,
                "dv_impulsive_mps": self.dv_impulsive_mps, "dv_mps": self.dv_mps,
                "dv_normal_mps": self.dv_normal_mps, "duration_s": self.duration_s,
                "arc_deg": math.degrees(self.arc_rad), "propellant_kg": self.propellant_kg}


def out_of_plane_burn(delta_i_rad: float, a_m: float, mass_kg: float, satellite: Satellite,
                      node: Literal["ascending", "descending"] = "ascending") -> OutOfPlaneBurn:
    """The burn that changes the inclination by ``delta_i_rad`` at ``node`` (the module: ΔV = 2V sin(Δi/2),
    finite-burn arc loss sinc(nτ/2) with the satellite's thrust and Isp)."""
    di = _real("delta_i_rad", delta_i_rad)
    if not (abs(di) <= math.radians(5.0)):
        raise InputError(f"delta_i_rad = {di!r} rad is outside ±{math.radians(5.0):.4f} rad (±5°)")
    a = _real("a_m", a_m)
    if not (6.4e6 < a < 1e8):
        raise InputError(f"a_m = {a!r} m is outside (6.4e6, 1e8) m")
    m = _real("mass_kg", mass_kg)
    if not (0.0 < m <= 1e5):
        raise InputError(f"mass_kg = {m!r} kg is outside (0, 1e5] kg")
    if node not in ("ascending", "descending"):
        raise InputError(f"node = {node!r} is not 'ascending' or 'descending'")
    v = math.sqrt(MU_EARTH / a)
    n = v / a
    dv_imp = 2.0 * v * math.sin(abs(di) / 2.0)
    dv = dv_imp
    tau = arc = 0.0
    for _ in range(20):
        tau = burn_duration_s(m, dv, satellite) if dv > 0 else 0.0
        arc = n * tau
        half = 0.5 * arc
        eff = math.sin(half) / half if half > 1e-12 else 1.0
        new = dv_imp / eff
        if abs(new - dv) < 1e-12:
            dv = new
            break
        dv = new
    tau = burn_duration_s(m, dv, satellite) if dv > 0 else 0.0
    sign = 1.0 if node == "ascending" else -1.0
    return OutOfPlaneBurn(delta_i_rad=di, node=node, u_rad=0.0 if node == "ascending" else math.pi,
                          dv_impulsive_mps=dv_imp, dv_mps=dv, dv_normal_mps=math.copysign(dv, di) * sign,
                          duration_s=tau, arc_rad=n * tau, propellant_kg=propellant_for_dv(m, dv, satellite.isp_s)
                          if dv > 0 else 0.0)


def node_burn_mean_a_change_per_rad(a_m: float, i_rad: float) -> float:
    """Mean semi-major axis (m per rad of Δi) a plane change at a node adds with the osculating a unchanged: the
    J2 short-period term of a near-circular orbit, ``a − ā = (3 J2 R²/(2ā)) sin²i cos 2u`` (Kozai 1959; Vallado
    §9.6), is ``(3 J2 R²/(2ā)) sin²i`` at u = 0 or π, so ``Δā = −(3 J2 R²/ā) sin i cos i Δi`` (+2.7 km/rad for
    CBERS: +4 m for 0.086°)."""
    a = _real("a_m", a_m)
    i = _real("i_rad", i_rad)
    if not (6.4e6 < a < 1e8):
        raise InputError(f"a_m = {a!r} m is outside (6.4e6, 1e8) m")
    return -3.0 * J2 * R_EARTH**2 / a * math.sin(i) * math.cos(i)


def rotation_tangential_mps(dv_impulsive_mps: float, delta_i_rad: float) -> float:
    """Tangential component (m/s, RTN T) of the impulse that turns the velocity by |Δi| without changing its
    size: ``ΔV = v' − v`` lies |Δi|/2 behind the normal, ``T = −ΔV sin(|Δi|/2) = −2V sin²(|Δi|/2)`` (a normal-only
    impulse of the same size would raise a by ``a ΔV²/V²``, 1.8 m for 3.8 m/s on CBERS)."""
    return -abs(dv_impulsive_mps) * math.sin(0.5 * abs(delta_i_rad))


def split_plane_change(delta_i_rad: float, a_m: float, mass_kg: float, satellite: Satellite,
                       max_arc_rad: float = math.radians(20.0)) -> tuple[OutOfPlaneBurn, ...]:
    """An inclination change split into equal burns at successive nodes (ascending, descending, ...: half an
    orbit apart), as few as keep each burn's arc n τ within ``max_arc_rad`` (20°: a sinc loss under 0.6 %);
    the mass falls burn by burn."""
    arc_max = _real("max_arc_rad", max_arc_rad)
    if not (math.radians(1.0) <= arc_max <= math.pi):
        raise InputError(f"max_arc_rad = {arc_max!r} rad is outside [{math.radians(1.0):.4f}, pi] rad")
    whole = out_of_plane_burn(delta_i_rad, a_m, mass_kg, satellite)
    n = math.sqrt(MU_EARTH / a_m**3)
    arc_impulsive = n * burn_duration_s(mass_kg, whole.dv_impulsive_mps, satellite) if whole.dv_mps > 0 else 0.0
    count = max(1, math.ceil(arc_impulsive / arc_max))
    while True:
        burns: list[OutOfPlaneBurn] = []
        m = mass_kg
        for j in range(count):
            node: Literal["ascending", "descending"] = "ascending" if j % 2 == 0 else "descending"
            b = out_of_plane_burn(delta_i_rad / count, a_m, m, satellite, node)
            burns.append(b)
            m -= b.propellant_kg
        if max(b.arc_rad for b in burns) <= arc_max or count > 1000:
            return tuple(burns)
        count += 1
