"""Out-of-plane maneuvers of a plan that holds the local time of the descending node in a band.

Methods
-------
* **Model.** The local-time parabola of ``models.ltdn`` (``ℓ = ℓ0 + k δi t + k i̇ t²/2``, minutes from the
  nominal LTDN; δi the inclination above the one that holds the LTDN still) advanced burn to burn; each
  burn changes δi by its Δi and leaves ℓ continuous (a plane change at the node does not move the node).
* **Decisions** (the conservative law of ``planner.ltdn_law``, Kuga Eqs 13-20 carried over, docs/ltdn.md):
  a burn when the fast worst case of the prediction (drift ``(1 + ξ) i̇``) reaches the boundary the drift
  drives towards (−B for i̇ < 0): an open-loop plan cannot wait for the LTDN to be seen there (the cycle is
  then the law's shortest, Kuga's Δt_min); it leaves the
  bias ``sqrt(1−ξ)·δi_opt(ℓ) − ε`` whose apex touches the far boundary, ``δi_opt(ℓ) = sqrt(2(B − ℓ)|i̇|/k)``
  (from any ℓ in the band; ``2 sqrt(B|i̇|/k)`` from the boundary). At the plan epoch a burn is made at once
  when the current parabola would leave through the far boundary (too much bias) or ℓ is outside the band
  (below: the same formula; above: the bias that brings ℓ back to the far boundary in ``RECOVERY_S``).
  Successive maneuvers are therefore about one law interval apart (years for ±10 min): their own spacing.
* **Burns.** Each Δi is split into equal burns at successive nodes (``planner.ltdn_law.split_plane_change``,
  arc ≤ 20°) from the first node after the decision. The node times follow the mean argument of latitude
  ``u0 + u̇ t`` less the phase the ground-track control gives the satellite as the node moves
  (``ν (ℓ − ℓ0) π/720``, argument ``revs_per_day``). A plane change moves the node rate by ``∂Ω̇/∂i Δi``
  and the argument of latitude's by ``∂u̇/∂i Δi``, so the ground track's drift rate by
  ``R (∂Ω̇/∂i + ∂u̇/∂i/ν) Δi`` (2.3 km/day from the node for CBERS's 0.176°, +8 % from u̇): each burn carries
  the tangential component that cancels it (``Δa_c = (∂Ω̇/∂i + ∂u̇/∂i/ν) Δi · T_te a/(3π)``, the inverse of
  Galski Eq 13) so the in-plane plan's drift prediction still holds; vector-added to the normal ΔV it costs
  almost nothing (√(ΔV_N² + ΔV_T²)). The Δa_c moves the node rate too (∂Ω̇/∂a, −0.7 % of the Δi's): the Δi
  is sized so the two together make the law's bias.
* **Cost.** Out-of-plane ΔV and propellant are booked per maneuver, apart from the in-plane ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from models.constants import MU_EARTH, R_EARTH
from models.errors import InputError
from models.ltdn import MINUTES_PER_RAD
from models.satellite import Satellite, propellant_for_dv
from planner.ltdn_law import (
    OutOfPlaneBurn,
    conservative,
    node_burn_mean_a_change_per_rad,
    out_of_plane_burn,
    rotation_tangential_mps,
    split_plane_change,
)

RECOVERY_S = 30 * 86400.0  # s: an LTDN above the far boundary is brought back to it within 30 days
_MAX_MANEUVERS = 1000


@dataclass(frozen=True)
class NodeBurn:
    """One burn of an out-of-plane maneuver: at ``t_s`` (s since the plan epoch, the centre, on a node)."""

    t_s: float
    node: Literal["ascending", "descending"]
    u_rad: float
    delta_i_rad: float
    dv_rtn_mps: tuple[float, float, float]  # (0, tangential, normal)
    dv_mps: float
    duration_s: float
    propellant_kg: float


@dataclass(frozen=True)
class OutOfPlaneManeuver:
    epoch_s: float  # the decision time (the first burn is at the next node)
    delta_i_rad: float
    coupled_delta_a_m: float  # tangential part: keeps the ground track's drift rate
    burns: tuple[NodeBurn, ...]
    offset_at_burn_min: float
    bias_after_rad: float
    reason: str

    @property
    def total_dv_mps(self) -> float:
        return float(sum(b.dv_mps for b in self.burns))

    @property
    def propellant_kg(self) -> float:
        return float(sum(b.propellant_kg for b in self.burns))


@dataclass(frozen=True)
class LtdnSchedule:
    maneuvers: tuple[OutOfPlaneManeuver, ...]
    half_band_min: float
    xi: float
    epsilon_rad: float
    law_min_interval_s: float
    law_max_interval_s: float
    law_bias_rad: float
    t_s: np.ndarray  # prediction of the parabola model, with the maneuvers
    offset_min: np.ndarray
    message: str

    @property
    def max_excursion_min(self) -> float:
        return float(np.max(np.abs(self.offset_min))) if self.offset_min.size else 0.0


def _node_times(t_from: float, count: int, u0_rad: float, u_dot: float) -> list[tuple[float, str]]:
    """The next ``count`` node passes after ``t_from`` (mean argument of latitude u0 + u̇ t through k π)."""
    u = u0_rad + u_dot * t_from
    k = math.floor(u / math.pi) + 1
    out = []
    for j in range(count):
        m = k + j
        out.append(((m * math.pi - u0_rad) / u_dot, "ascending" if m % 2 == 0 else "descending"))
    return out


def _with_compensation(b: OutOfPlaneBurn, dv_t: float, mass_kg: float, sat: Satellite) -> tuple[float, float, float]:
    dv = math.hypot(b.dv_mps, dv_t)
    dur = b.duration_s * dv / b.dv_mps if b.dv_mps > 0 else 0.0
    return dv, dur, propellant_for_dv(mass_kg, dv, sat.isp_s) if dv > 0 else 0.0


@dataclass(frozen=True)
class NodeBurnGeometry:
    """What turns a bias change at a decision time into node burns (:func:`make_maneuver`): the parabola's
    constants, the ground-track phase, the drift-rate compensation (see :func:`plan_ltdn`'s arguments)."""

    offset0_min: float
    bias0_rad: float
    gain_min_per_s_per_rad: float
    l2_min_per_s2: float
    a_m: float
    u0_rad: float
    u_dot_rad_s: float
    satellite: Satellite
    revs_per_day: float
    dadi_m_per_rad: float  # mean a per rad of Δi that keeps the ground track's drift rate
    da_node_m_per_rad: float  # mean a per rad the plane change makes by itself at the node
    rho: float  # bias per unit Δi from the compensation's Δa (∂Ω̇/∂a Δa_c / ∂Ω̇/∂i)
    rotation: bool  # each burn's ΔV turns the velocity without changing its size
    phase_t_s: np.ndarray | None
    phase_rad: np.ndarray | None


def node_burn_geometry(*, offset0_min: float, bias0_rad: float, gain_min_per_s_per_rad: float, l2_min_per_s2: float,
                       d_raan_dot_d_i: float, a_m: float, nodal_day_s: float, u0_rad: float, u_dot_rad_s: float,
                       satellite: Satellite, revs_per_day: float = 0.0, d_u_dot_d_i: float = 0.0,
                       d_raan_dot_d_a: float = 0.0, i_rad: float | None = None, phase_t_s: np.ndarray | None = None,
                       phase_rad: np.ndarray | None = None) -> NodeBurnGeometry:
    d_rate = d_raan_dot_d_i + (d_u_dot_d_i / revs_per_day if revs_per_day > 0 else 0.0)  # ∂(Ω̇ + u̇/ν)/∂i
    dadi = d_rate * nodal_day_s * a_m / (3.0 * math.pi)  # m of a per rad of i keeping the D rate
    da_node = node_burn_mean_a_change_per_rad(a_m, i_rad) if i_rad is not None else 0.0  # made by the Δi itself
    rho = d_raan_dot_d_a * dadi / d_raan_dot_d_i if d_raan_dot_d_i else 0.0  # bias per Δi from the Δa_c
    return NodeBurnGeometry(offset0_min, bias0_rad, gain_min_per_s_per_rad, l2_min_per_s2, a_m, u0_rad, u_dot_rad_s,
                            satellite, revs_per_day, dadi, da_node, rho, i_rad is not None, phase_t_s, phase_rad)


def make_maneuver(g: NodeBurnGeometry, t: float, ell: float, bias: float, new_bias: float, mass_kg: float,
                  reason: str) -> OutOfPlaneManeuver:
    """The out-of-plane maneuver decided at ``t`` (LTDN offset ``ell``) that takes the bias from ``bias`` to
    ``new_bias``: its Δi split into node burns from the first node after ``t``, each with its tangential part."""
    di = (new_bias - bias) / (1.0 + g.rho)
    burns = split_plane_change(di, g.a_m, mass_kg, g.satellite)
    k, l2 = g.gain_min_per_s_per_rad, g.l2_min_per_s2
    if g.phase_t_s is not None and g.phase_rad is not None:
        ell_free = g.offset0_min + k * g.bias0_rad * t + 0.5 * l2 * t * t  # ℓ had no maneuver been made
        u_lag = g.revs_per_day * (ell - ell_free) / MINUTES_PER_RAD - float(np.interp(t, g.phase_t_s, g.phase_rad))
    else:
        u_lag = g.revs_per_day * (ell - g.offset0_min) / MINUTES_PER_RAD  # rad
    times = _node_times(t, len(burns), g.u0_rad - u_lag, g.u_dot_rad_s)
    v = math.sqrt(MU_EARTH / g.a_m)
    da_c = g.dadi_m_per_rad * di
    dv_t = v * (da_c - g.da_node_m_per_rad * di) / (2.0 * g.a_m) / len(burns)
    nb = []
    mass = mass_kg
    for (tb, node), burn in zip(times, burns, strict=True):
        bb = out_of_plane_burn(burn.delta_i_rad, g.a_m, mass, g.satellite, node)  # type: ignore[arg-type]
        dv_tb = dv_t + (rotation_tangential_mps(bb.dv_impulsive_mps, bb.delta_i_rad) if g.rotation else 0.0)
        dv, dur, dm = _with_compensation(bb, dv_tb, mass, g.satellite)
        nb.append(NodeBurn(t_s=tb, node=bb.node, u_rad=bb.u_rad, delta_i_rad=bb.delta_i_rad,
                           dv_rtn_mps=(0.0, dv_tb, bb.dv_normal_mps), dv_mps=dv, duration_s=dur, propellant_kg=dm))
        mass -= dm
    return OutOfPlaneManeuver(epoch_s=t, delta_i_rad=di, coupled_delta_a_m=da_c, burns=tuple(nb),
                              offset_at_burn_min=ell, bias_after_rad=new_bias, reason=reason)


def piecewise_prediction(pieces: list[tuple[float, float, float]], k: float, l2: float, horizon_s: float,
                         sample_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ℓ(t) sampled every ``sample_s`` over the horizon from the parabola's pieces ``(t_start, ℓ_start, bias)``
    (sorted, the first at 0)."""
    ts = np.arange(0.0, horizon_s + 0.5 * sample_s, sample_s)
    ts[-1] = min(ts[-1], horizon_s)
    offs = np.empty_like(ts)
    starts = np.array([p[0] for p in pieces])
    for j, tt in enumerate(ts):
        q = int(np.searchsorted(starts, tt, side="right") - 1)
        t_s, l_s, b_s = pieces[max(q, 0)]
        dt = tt - t_s
        offs[j] = l_s + k * b_s * dt + 0.5 * l2 * dt * dt
    return ts, offs


def plan_ltdn(*, offset0_min: float, bias0_rad: float, i_dot_rad_per_s: float, gain_min_per_s_per_rad: float,
              d_raan_dot_d_i: float, half_band_min: float, horizon_s: float, a_m: float, nodal_day_s: float,
              u0_rad: float, u_dot_rad_s: float, mass_kg: float, satellite: Satellite, xi: float = 0.05,
              epsilon_rad: float = 0.0, sample_s: float = 86400.0, revs_per_day: float = 0.0,
              d_u_dot_d_i: float = 0.0, d_raan_dot_d_a: float = 0.0, i_rad: float | None = None,
              phase_t_s: np.ndarray | None = None, phase_rad: np.ndarray | None = None) -> LtdnSchedule:
    """Out-of-plane maneuvers over ``horizon_s`` (the module). ``offset0_min`` ℓ(0), ``bias0_rad`` δi(0),
    ``gain_min_per_s_per_rad`` k, ``d_raan_dot_d_i`` ∂Ω̇/∂i (rad/s per rad) for the drift-rate compensation.

    ``revs_per_day`` ν = N + P/Q of a ground-track-maintained orbit: its node times carry the along-track phase
    the ground-track control makes of the node's own motion (D = R(δΩ + δu/ν) held, so u lags u0 + u̇ t by
    ν (ℓ(t) − ℓ(0)) π/720 rad: 72° for 20 min of LTDN on CBERS); 0 leaves the phase at u0 + u̇ t.
    ``d_u_dot_d_i`` ∂u̇/∂i (rad/s per rad: J2 moves the mean argument of latitude's rate with i, ≈ 8 % of the
    node's share of Ḋ for CBERS) joins ∂Ω̇/∂i in the drift-rate compensation, ``Ḋ = R(δΩ̇ + δu̇/ν)``;
    ``d_raan_dot_d_a`` ∂Ω̇/∂a (rad/s per m) counts the compensation's Δa in the node rate the maneuver leaves
    (the Δi is sized so that Δi + (∂Ω̇/∂a/∂Ω̇/∂i) Δa_c makes the bias). ``i_rad`` (the mean inclination):
    the tangential part leaves out the mean-a change the plane change makes itself at the node
    (``planner.ltdn_law.node_burn_mean_a_change_per_rad``); each burn's ΔV turns the velocity without changing its
    size (``rotation_tangential_mps``). ``phase_t_s``, ``phase_rad``: a measured phase of the satellite without
    out-of-plane maneuvers (its mean argument of latitude less u0 + u̇ t, e.g. from a truth run of the in-plane
    plan); the node times then take it, plus the lag of the maneuvers' own change of ℓ, instead of the lag of
    the model's ℓ."""
    if not (math.isfinite(horizon_s) and 0.0 < horizon_s <= 40 * 365.25 * 86400.0):
        raise InputError(f"horizon_s: {horizon_s} s is outside (0, 40 years]")
    if not math.isfinite(offset0_min) or abs(offset0_min) > 720.0:
        raise InputError(f"offset0_min: {offset0_min} min is outside ±720 min")
    law = conservative(i_dot_rad_per_s, gain_min_per_s_per_rad, half_band_min, xi, epsilon_rad)
    b = law.optimal.half_band_min
    k = law.optimal.gain_min_per_s_per_rad
    idot = i_dot_rad_per_s
    l2 = k * idot
    sgn = math.copysign(1.0, l2)  # the drift drives ℓ towards sgn·B
    near, far = sgn * b, -sgn * b

    def bias_from(ell: float) -> float:
        """Conservative bias (signed) whose apex from ℓ touches the far boundary."""
        opt = math.sqrt(max(0.0, 2.0 * abs(far - ell) * abs(idot) / abs(k)))
        return -sgn * max(0.0, math.sqrt(1.0 - law.xi) * opt - law.epsilon_rad)

    geom = node_burn_geometry(offset0_min=offset0_min, bias0_rad=bias0_rad, gain_min_per_s_per_rad=k, l2_min_per_s2=l2,
                              d_raan_dot_d_i=d_raan_dot_d_i, a_m=a_m, nodal_day_s=nodal_day_s, u0_rad=u0_rad,
                              u_dot_rad_s=u_dot_rad_s, satellite=satellite, revs_per_day=revs_per_day,
                              d_u_dot_d_i=d_u_dot_d_i, d_raan_dot_d_a=d_raan_dot_d_a, i_rad=i_rad,
                              phase_t_s=phase_t_s, phase_rad=phase_rad)
    mans: list[OutOfPlaneManeuver] = []
    t, ell, bias, mass = 0.0, offset0_min, bias0_rad, mass_kg
    pieces: list[tuple[float, float, float]] = []  # (t_start, ℓ_start, bias)
    messages = []
    first = True
    at_boundary = False
    while t < horizon_s and len(mans) < _MAX_MANEUVERS:
        # decide at t
        l1 = k * bias
        apex_gap = None
        reason = ""
        new_bias = None
        if at_boundary:
            new_bias, reason = bias_from(ell), (f"LTDN {ell:+.2f} min: a drift (1 + ξ) times faster would be at the "
                                                f"{near:+g} min boundary")
        elif sgn * (ell - near) > 1e-9:  # beyond the near boundary
            new_bias, reason = bias_from(ell), f"LTDN {ell:+.2f} min beyond the {near:+g} min boundary"
        elif sgn * (ell - far) < -1e-9:  # beyond the far boundary
            new_bias = (far - ell - 0.5 * l2 * RECOVERY_S**2) / (k * RECOVERY_S)
            reason = f"LTDN {ell:+.2f} min beyond the {far:+g} min boundary: back within {RECOVERY_S / 86400:.0f} days"
        elif first and sgn * (ell - near) >= -1e-9 and sgn * l1 >= 0.0:
            new_bias, reason = bias_from(ell), f"LTDN at the {near:+g} min boundary and drifting out"
        elif first:
            # would the current parabola cross the far boundary? (its apex beyond it)
            if l1 * l2 < 0:
                apex = ell - l1 * l1 / (2.0 * l2)
                apex_gap = sgn * (apex - far)
            if apex_gap is not None and apex_gap < 0:
                new_bias = bias_from(ell)
                reason = f"bias {math.degrees(bias):+.4f}° takes the LTDN past {far:+g} min"
        first = at_boundary = False
        if new_bias is not None:
            man = make_maneuver(geom, t, ell, bias, new_bias, mass, reason)
            mass -= man.propellant_kg
            mans.append(man)
            bias = new_bias
            l1 = k * bias
        pieces.append((t, ell, bias))
        # next time the fast worst case (drift (1 + ξ) i̇, the law's own uncertainty) reaches the near boundary:
        # an open-loop plan burns then, before a drift that fast would take the LTDN out (Kuga's Δt_min)
        # ℓ_w(τ) = ell + l1 τ + l2w τ²/2 = near, the positive root where ℓ_w moves outwards (from beyond the
        # boundary it first comes back in: that crossing is not a decision)
        l2w = l2 * (1.0 + law.xi)
        c0 = ell - near
        disc = l1 * l1 - 2.0 * l2w * c0
        tau = math.inf
        if disc >= 0:
            roots = [(-l1 + s * math.sqrt(disc)) / l2w for s in (1.0, -1.0)]
            pos = [r for r in roots if r > 1e-6 and sgn * (l1 + l2w * r) >= 0.0]
            if pos:
                tau = min(pos)
        if not math.isfinite(tau) or t + tau >= horizon_s:
            break
        t += tau
        ell = ell + l1 * tau + 0.5 * l2 * tau * tau  # the nominal ℓ there (inside the band by ξ of the curvature's)
        bias = bias + idot * tau
        at_boundary = True
    ts, offs = piecewise_prediction(pieces, k, l2, horizon_s, sample_s)
    if len(mans) >= _MAX_MANEUVERS:
        messages.append(f"stopped at {_MAX_MANEUVERS} maneuvers")
    msg = (f"{len(mans)} out-of-plane maneuvers (conservative LTDN law, ξ = {law.xi:g}, ±{b:g} min; "
           f"interval {law.min_interval_s / 86400:.0f}..{law.max_interval_s / 86400:.0f} days)")
    if messages:
        msg += "; " + "; ".join(messages)
    return LtdnSchedule(maneuvers=tuple(mans), half_band_min=b, xi=law.xi, epsilon_rad=law.epsilon_rad,
                        law_min_interval_s=law.min_interval_s, law_max_interval_s=law.max_interval_s,
                        law_bias_rad=law.bias_rad, t_s=ts, offset_min=offs, message=msg)


def drift_rate_change_m_per_s(d_raan_dot_d_i: float, delta_i_rad: float) -> float:
    """Change of the equator drift rate Ḋ (m/s) a plane change makes through the node rate: R ∂Ω̇/∂i Δi."""
    return R_EARTH * d_raan_dot_d_i * delta_i_rad
