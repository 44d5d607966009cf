"""Dead-band maintenance laws of Kuga, Lopes & Rao (ISTS 1996, "Orbit control analyses of the CBERS
mission"): optimal (Eqs 7-12), conservative (Eqs 13-20), relaxed (Eqs 21-36, reconstructed, see
``docs/relaxed_strategy.md``) and left-boundary (Eqs 37-45) semi-major-axis offsets.

Conventions (SI throughout: m, s, m/s):

* ``L(t)`` is the ground-track position measured from the *right* (east) boundary of the dead-band
  towards the left one; the dead-band is ``[0, ΔL]`` with ``ΔL`` its full width.
* Kuga Eq 7: ``L(t) = K (δa0 t + ȧ t²/2)`` with ``K = 3 Ω_rel R_e / (2 ā)``. Kuga's Eq 5 uses the
  Earth rotation rate Ω_⊕; the accurate choice for a sun-synchronous orbit is the rotation relative to
  the orbit plane, ``Ω_rel = ω_E − Ω̇_SSO`` (DESIGN.md; a 0.27 % difference).
* ``ȧ < 0`` is the (mean) decay rate of the semi-major axis, ``ξ`` its relative uncertainty
  (``ȧ_eff ∈ [ȧ(1+ξ), ȧ(1−ξ)]``, Eq 13) and ``ε`` the accuracy of a realised offset
  (``δa_eff ∈ [δa − ε, δa + ε]``, Eq 14).

Every interval is non-negative and never NaN; ``math.inf`` is used (and documented) only for limits
that are genuinely unbounded (``Δt_inf`` with ε = 0, "never reaches the left boundary"). ``to_dict``
maps such infinities to ``None`` so the dictionaries are JSON-ready.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from models.constants import OMEGA_EARTH, R_EARTH, SECONDS_PER_DAY, SUN_MEAN_MOTION
from models.errors import InputError
from planner.plan import Infeasibility
from planner.validation import real as _real

__all__ = [
    "OMEGA_REL",
    "ConservativeLaw",
    "LeftBoundaryLaw",
    "OptimalLaw",
    "RelaxedLaw",
    "Selection",
    "Strategy",
    "conservative",
    "drift_gain_per_s",
    "left_boundary",
    "optimal",
    "relaxed",
    "select_strategy",
]

OMEGA_REL = OMEGA_EARTH - SUN_MEAN_MOTION  # rad/s, Earth rotation relative to a sun-synchronous orbit plane

Strategy = Literal["optimal", "conservative", "relaxed", "left-boundary", "none"]

# Allowed input ranges (physical meaning in the messages).
_MAX_DECAY_MPS = 1.0  # m/s (86 km/day): far beyond any linear-decay regime
_MAX_DEADBAND_M = math.pi * R_EARTH  # m, half the equator
_MAX_A_REF_M = 1.0e8  # m
_MAX_EPSILON_FRACTION = 0.01  # ε ≤ 1 % of ā: beyond it the linearised Eq 2 is meaningless


# --------------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------------
def _check_decay(decay_rate_mps: object) -> float:
    adot = _real("decay_rate_mps", decay_rate_mps)
    if not (-_MAX_DECAY_MPS <= adot < 0.0):
        raise InputError(
            f"decay_rate_mps = {adot!r} m/s is outside the allowed range [-{_MAX_DECAY_MPS}, 0) m/s: "
            "the semi-major axis must be decaying (ȧ < 0)"
        )
    return adot


def _check_deadband(deadband_m: object) -> float:
    dl = _real("deadband_m", deadband_m)
    if not (0.0 < dl <= _MAX_DEADBAND_M):
        raise InputError(
            f"deadband_m = {dl!r} m is outside the allowed range (0, {_MAX_DEADBAND_M:.1f}] m "
            "(full dead-band width ΔL)"
        )
    return dl


def _check_a_ref(a_ref_m: object) -> float:
    a = _real("a_ref_m", a_ref_m)
    if not (R_EARTH < a <= _MAX_A_REF_M):
        raise InputError(f"a_ref_m = {a!r} m is outside the allowed range ({R_EARTH}, {_MAX_A_REF_M}] m")
    return a


def _check_xi(xi: object) -> float:
    x = _real("xi", xi)
    if not (0.0 <= x < 1.0):
        raise InputError(f"xi = {x!r} is outside the allowed range [0, 1) (relative decay-rate accuracy)")
    return x


def _check_epsilon(epsilon_m: object, a_ref_m: float) -> float:
    eps = _real("epsilon_m", epsilon_m)
    eps_max = _MAX_EPSILON_FRACTION * a_ref_m
    if not (0.0 <= eps <= eps_max):
        raise InputError(
            f"epsilon_m = {eps!r} m is outside the allowed range [0, {eps_max:.1f}] m "
            f"(0 to {_MAX_EPSILON_FRACTION:g} a_ref_m: offset accuracy of a maneuver)"
        )
    return eps


def _days(seconds: float) -> float | None:
    """Seconds -> days for JSON; infinity (an unbounded limit) becomes ``None``."""
    return seconds / SECONDS_PER_DAY if math.isfinite(seconds) else None


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None


def drift_gain_per_s(a_ref_m: float) -> float:
    """``K = 3 Ω_rel R_e / (2 ā)`` of Kuga Eq 5/7 [1/s]: drift rate of the equator crossing per metre of
    semi-major-axis offset (≈ 8.41 m/day per m for CBERS)."""
    a = _check_a_ref(a_ref_m)
    return 1.5 * OMEGA_REL * R_EARTH / a


# --------------------------------------------------------------------------------------------------
# optimal strategy (Eqs 7-12)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class OptimalLaw:
    """Nominally optimal right-boundary law (no inaccuracies).

    ``offset_m`` δa0 (Eq 11), ``interval_s`` Δt (Eq 12), ``peak_time_s`` t* (Eq 9) when the track touches
    the left boundary ``L = ΔL`` (Eq 10).
    """

    offset_m: float
    interval_s: float
    peak_time_s: float
    decay_rate_mps: float
    deadband_m: float
    a_ref_m: float
    drift_gain_per_s: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "strategy": "optimal",
            "offset_m": self.offset_m,
            "interval_days": _days(self.interval_s),
            "peak_time_days": _days(self.peak_time_s),
            "decay_rate_m_per_day": self.decay_rate_mps * SECONDS_PER_DAY,
            "deadband_m": self.deadband_m,
            "a_ref_m": self.a_ref_m,
            "drift_gain_m_per_day_per_m": self.drift_gain_per_s * SECONDS_PER_DAY,
        }


def optimal(decay_rate_mps: float, deadband_m: float, a_ref_m: float) -> OptimalLaw:
    """Kuga Eqs 9-12.

    Eq 7 ``L = K(δa0 t + ȧ t²/2)`` peaks at ``t* = −δa0/ȧ`` (Eq 9) with ``L(t*) = −K δa0²/(2ȧ)``
    (Eq 10); setting the peak to ΔL gives ``δa0 = sqrt(−2ȧΔL/K) = sqrt(−(4/3) ā ȧ ΔL/(Ω R))`` (Eq 11)
    and the track returns to the right boundary at ``Δt = −2δa0/ȧ`` (Eq 12).
    """
    adot = _check_decay(decay_rate_mps)
    dl = _check_deadband(deadband_m)
    a = _check_a_ref(a_ref_m)
    k = drift_gain_per_s(a)
    rate = -adot
    da0 = math.sqrt(2.0 * rate * dl / k)
    t_star = da0 / rate
    return OptimalLaw(
        offset_m=da0,
        interval_s=2.0 * t_star,
        peak_time_s=t_star,
        decay_rate_mps=adot,
        deadband_m=dl,
        a_ref_m=a,
        drift_gain_per_s=k,
    )


# --------------------------------------------------------------------------------------------------
# conservative strategy (Eqs 13-20)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ConservativeLaw:
    """Conservative right-boundary law (Kuga Eqs 13-20).

    ``offset_m`` δa_c (Eq 18); ``min_interval_s``/``max_interval_s`` the guaranteed bounds of the
    effective cycle (Eq 19/20, re-derived); ``nominal_interval_s`` the cycle if ȧ and δa_c are realised
    exactly. ``degenerate`` flags ``δa0 sqrt(1−ξ) < 2ε``: the worst realisation starts with a negative
    offset and crosses the right boundary at once, so ``min_interval_s`` is 0 (the printed formula would
    be negative) and the law guarantees nothing.
    """

    offset_m: float
    min_interval_s: float
    max_interval_s: float
    nominal_interval_s: float
    optimal_offset_m: float
    optimal_interval_s: float
    xi: float
    epsilon_m: float
    degenerate: bool
    note: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "strategy": "conservative",
            "offset_m": self.offset_m,
            "min_interval_days": _days(self.min_interval_s),
            "max_interval_days": _days(self.max_interval_s),
            "nominal_interval_days": _days(self.nominal_interval_s),
            "optimal_offset_m": self.optimal_offset_m,
            "optimal_interval_days": _days(self.optimal_interval_s),
            "xi": self.xi,
            "epsilon_m": self.epsilon_m,
            "degenerate": self.degenerate,
            "note": self.note,
        }


def conservative(
    decay_rate_mps: float, deadband_m: float, xi: float, epsilon_m: float, a_ref_m: float
) -> ConservativeLaw:
    """Kuga Eqs 13-20, with Eq 20 re-derived (it is garbled in the text).

    Derivation. A realisation ``(δa_e, ȧ_e)`` with ``δa_e > 0`` follows ``L = K(δa_e t + ȧ_e t²/2)``,
    peaks at ``K δa_e²/(2|ȧ_e|)`` and returns to the right boundary at ``Δt_e = 2δa_e/|ȧ_e|`` (Eq 19).
    (Eq 15 drops the factor 1/2 of Eq 10 on both sides of Eq 16; it cancels.) The peak is largest for
    ``δa_e = δa_c + ε`` and the slowest decay ``|ȧ_e| = |ȧ|(1−ξ)`` (Eqs 13-15); equating it to ΔL
    (Eq 16) gives ``δa_c = sqrt(1−ξ) δa0 − ε`` (Eq 18). Then

    * ``Δt_min`` — smallest offset ``δa_c − ε`` with the fastest decay ``|ȧ|(1+ξ)``:
      ``Δt_min = 2(δa_c − ε)/(|ȧ|(1+ξ)) = (sqrt(1−ξ) − 2ε/δa0)/(1+ξ) · Δt``;
    * ``Δt_max`` — largest offset ``δa_c + ε = sqrt(1−ξ) δa0`` with the slowest decay ``|ȧ|(1−ξ)``:
      ``Δt_max = 2 sqrt(1−ξ) δa0/(|ȧ|(1−ξ)) = Δt/sqrt(1−ξ)``.

    Both agree with DESIGN.md. The printed Eq 20 has a spurious ``δa0/ȧ`` factor and lost the ``/δa0``
    under ``2ε``; its ``sqrt(1−ξ)/(1−ξ)`` equals ``1/sqrt(1−ξ)``. Both bounds are attained at the
    corners of the uncertainty box. If ``δa0 sqrt(1−ξ) < 2ε`` the smallest realised offset is negative,
    the track leaves the dead-band through the right boundary immediately, and the law is flagged
    ``degenerate`` (``min_interval_s = 0``).
    """
    opt = optimal(decay_rate_mps, deadband_m, a_ref_m)
    x = _check_xi(xi)
    eps = _check_epsilon(epsilon_m, opt.a_ref_m)
    rate = -opt.decay_rate_mps
    da0 = opt.offset_m
    sq = math.sqrt(1.0 - x)
    dac = sq * da0 - eps
    dt_min_raw = 2.0 * (dac - eps) / (rate * (1.0 + x))
    dt_max = opt.interval_s / sq
    degenerate = da0 * sq < 2.0 * eps
    if degenerate:
        note = (
            f"degenerate: δa0·sqrt(1−ξ) = {da0 * sq:.6g} m < 2ε = {2.0 * eps:.6g} m; the worst-case "
            "offset δa_c − ε is negative and the track crosses the right boundary at once (Kuga, after Eq 20)"
        )
    else:
        note = "track guaranteed inside [0, ΔL]; maneuvers only at the right boundary"
    return ConservativeLaw(
        offset_m=dac,
        min_interval_s=max(0.0, dt_min_raw),
        max_interval_s=dt_max,
        nominal_interval_s=max(0.0, 2.0 * dac / rate),
        optimal_offset_m=da0,
        optimal_interval_s=opt.interval_s,
        xi=x,
        epsilon_m=eps,
        degenerate=degenerate,
        note=note,
    )


# --------------------------------------------------------------------------------------------------
# left-boundary maneuver (Eqs 37-45)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LeftBoundaryLaw:
    """Left-boundary (altitude-decreasing) law, Kuga Eqs 37-43.

    ``offset_m`` δa_L = −ε (Eq 40); ``min_interval_s`` Δt_L,min (Eq 42) and ``max_interval_s``
    Δt_L,max (Eq 43), the time for the track to cross the whole dead-band back to the right boundary.
    ``infinite_limit_s`` is Δt_inf = ΔL/(2Kε), the ȧ → 0 limit of Δt_L,min (Eq 45); ``math.inf`` when
    ε = 0.
    """

    offset_m: float
    min_interval_s: float
    max_interval_s: float
    infinite_limit_s: float
    xi: float
    epsilon_m: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "strategy": "left-boundary",
            "offset_m": self.offset_m,
            "min_interval_days": _days(self.min_interval_s),
            "max_interval_days": _days(self.max_interval_s),
            "infinite_limit_days": _days(self.infinite_limit_s),
            "xi": self.xi,
            "epsilon_m": self.epsilon_m,
        }


def left_boundary(
    decay_rate_mps: float, deadband_m: float, xi: float, epsilon_m: float, a_ref_m: float
) -> LeftBoundaryLaw:
    """Kuga Eqs 37-45 with the boundary conditions of Eqs 42/43 corrected.

    After a maneuver at the left boundary the excursion ``L'`` is measured from that boundary (Eqs 37,
    38): ``L'_min = K[(δa_L − ε)t + ȧ(1+ξ)t²/2]``, ``L'_max = K[(δa_L + ε)t + ȧ(1−ξ)t²/2]``. Eq 39
    ``dL'_max/dt(0) = 0`` (the fastest westward realisation just grazes the left boundary) gives
    ``δa_L = −ε`` (Eq 40). The cycle ends when the track has crossed the whole dead-band back to the
    right boundary, i.e. ``L' = −ΔL`` — the printed conditions ``L'_min(t) = 0`` and ``L'_max(t) = 0``
    are only met at ``t = 0``. With ``D = ΔL/K``:

    * ``Δt_L,min``: ``L'_min = −ΔL`` ⇔ ``|ȧ|(1+ξ)t²/2 + 2εt − D = 0``, so
      ``Δt_L,min = 2D/(2ε + sqrt(4ε² + 2|ȧ|(1+ξ)D)) = (sqrt((ε/δa0)² + (1+ξ)/4) − ε/δa0)/(1+ξ) · Δt`` —
      identical to the printed Eq 42 (only its condition is mis-printed);
    * ``Δt_L,max``: ``L'_max = −K|ȧ|(1−ξ)t²/2 = −ΔL``, so ``Δt_L,max = sqrt(2D/(|ȧ|(1−ξ)))
      = Δt/(2 sqrt(1−ξ)) = Δt_max/2`` — the printed value of Eq 43 is right once its condition reads
      ``L'_max(t) = −ΔL``;
    * Eq 45: as ȧ → 0 (δa0 → 0), ``Δt_L,min → D/(2ε) = Δt_inf``.
    """
    opt = optimal(decay_rate_mps, deadband_m, a_ref_m)
    x = _check_xi(xi)
    eps = _check_epsilon(epsilon_m, opt.a_ref_m)
    rate = -opt.decay_rate_mps
    d = opt.deadband_m / opt.drift_gain_per_s
    q_fast = rate * (1.0 + x)
    q_slow = rate * (1.0 - x)
    dt_lmin = 2.0 * d / (2.0 * eps + math.sqrt(4.0 * eps * eps + 2.0 * q_fast * d))
    dt_lmax = math.sqrt(2.0 * d / q_slow)
    dt_inf = d / (2.0 * eps) if eps > 0.0 else math.inf
    return LeftBoundaryLaw(
        offset_m=-eps if eps > 0.0 else 0.0,  # no signed zero in JSON
        min_interval_s=dt_lmin,
        max_interval_s=dt_lmax,
        infinite_limit_s=dt_inf,
        xi=x,
        epsilon_m=eps,
    )


# --------------------------------------------------------------------------------------------------
# relaxed strategy (Eqs 21-36, reconstructed)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RelaxedLaw:
    """Relaxed right-boundary law (Kuga Eqs 21-36, reconstructed; ``docs/relaxed_strategy.md``).

    ``offset_m`` δa_r maximises the guaranteed cycle ``min(t_R, t_L)``; ``interval_s`` is that cycle,
    Δt_r (Eq 32). ``right_return_s`` t_R is when the slowest-drifting realisation returns to the right
    boundary, ``left_reach_s`` t_L when the fastest one first reaches the left boundary (``math.inf``:
    never, only grazes it). ``relaxes_conservative`` is False when no relaxation helps
    (Δt_min ≥ Δt_L,max): the maximiser is then the conservative offset δa_c itself.
    ``infinite_limit_s`` Δt_inf = ΔL/(2Kε) is the ȧ → 0 limit of Δt_r (Eq 45; ``math.inf`` if ε = 0).
    """

    offset_m: float
    interval_s: float
    right_return_s: float
    left_reach_s: float
    infinite_limit_s: float
    conservative_offset_m: float
    relaxes_conservative: bool
    xi: float
    epsilon_m: float
    note: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "strategy": "relaxed",
            "offset_m": self.offset_m,
            "interval_days": _days(self.interval_s),
            "right_return_days": _days(self.right_return_s),
            "left_reach_days": _days(self.left_reach_s),
            "infinite_limit_days": _days(self.infinite_limit_s),
            "conservative_offset_m": self.conservative_offset_m,
            "relaxes_conservative": self.relaxes_conservative,
            "xi": self.xi,
            "epsilon_m": self.epsilon_m,
            "note": self.note,
        }


def relaxed(
    decay_rate_mps: float, deadband_m: float, xi: float, epsilon_m: float, a_ref_m: float
) -> RelaxedLaw:
    """Relaxed strategy, reconstructed (the paper's Eqs 21-36 are missing from the text).

    After a right-boundary maneuver with offset δa_r the realisations are bounded by the envelopes
    (the "Eqs 27, 28" that Eqs 37/38 copy) ``L_min = K[(δa_r − ε)t − q₊t²/2]`` and
    ``L_max = K[(δa_r + ε)t − q₋t²/2]``, ``q± = |ȧ|(1 ± ξ)``; both are attained by corner
    realisations, so the guaranteed time to the next maneuver is ``T(δa_r) = min(t_R, t_L)`` with

    * ``t_R = 2(δa_r − ε)/q₊`` (``L_min`` back at the right boundary; 0 if δa_r ≤ ε), increasing;
    * ``t_L = [b − sqrt(b² − 2q₋D)]/q₋``, ``b = δa_r + ε``, ``D = ΔL/K`` (``L_max`` first reaches ΔL);
      infinite for ``δa_r ≤ δa_c`` (the conservative offset: ``L_max`` at most grazes ΔL), then
      decreasing from ``Δt_L,max = Δt_max/2`` towards 0.

    Hence (case B) if ``Δt_min < Δt_L,max`` the maximum is the crossing ``t_R = t_L = T``. Substituting
    ``δa_r = ε + q₊T/2`` into ``L_max(T) = ΔL`` gives ``|ȧ|ξT² + 2εT − D = 0``:

        ``Δt_r = D / (ε + sqrt(ε² + |ȧ|ξD))``,   ``δa_r = ε + |ȧ|(1+ξ)Δt_r/2``.

    Otherwise (case A, ``Δt_min ≥ Δt_L,max``) the maximiser is δa_c with ``T = Δt_min``: the
    conservative law is already best. As ȧ → 0, ``Δt_r → D/(2ε) = Δt_inf`` (Eq 45), and since
    ``(1+ξ)/2 > ξ`` the left-boundary root of ``|ȧ|(1+ξ)T²/2 + 2εT − D = 0`` is smaller: Eq 44
    ``Δt_L,min < Δt_r``.
    """
    cons = conservative(decay_rate_mps, deadband_m, xi, epsilon_m, a_ref_m)
    lb = left_boundary(decay_rate_mps, deadband_m, xi, epsilon_m, a_ref_m)
    opt = optimal(decay_rate_mps, deadband_m, a_ref_m)
    x, eps = cons.xi, cons.epsilon_m
    rate = -opt.decay_rate_mps
    d = opt.deadband_m / opt.drift_gain_per_s
    dt_min_raw = 2.0 * (cons.offset_m - eps) / (rate * (1.0 + x))
    if dt_min_raw < lb.max_interval_s:
        t = d / (eps + math.sqrt(eps * eps + rate * x * d))
        dar = eps + rate * (1.0 + x) * t / 2.0
        return RelaxedLaw(
            offset_m=dar,
            interval_s=t,
            right_return_s=t,
            left_reach_s=t,
            infinite_limit_s=lb.infinite_limit_s,
            conservative_offset_m=cons.offset_m,
            relaxes_conservative=True,
            xi=x,
            epsilon_m=eps,
            note=(
                "offset above δa_c: the track may reach the left boundary (then a left-boundary "
                "maneuver δa_L = −ε follows, cycle ≥ Δt_L,min < Δt_r, Eq 44)"
            ),
        )
    return RelaxedLaw(
        offset_m=cons.offset_m,
        interval_s=cons.min_interval_s,
        right_return_s=cons.min_interval_s,
        left_reach_s=math.inf,
        infinite_limit_s=lb.infinite_limit_s,
        conservative_offset_m=cons.offset_m,
        relaxes_conservative=False,
        xi=x,
        epsilon_m=eps,
        note="Δt_min ≥ Δt_L,max: no relaxation lengthens the guaranteed cycle; the maximiser is δa_c",
    )


# --------------------------------------------------------------------------------------------------
# strategy selection
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Selection:
    """The strategy chosen for a right-boundary (or, with ``at_left_boundary``, a left-boundary) maneuver.

    ``offset_m`` is the semi-major-axis offset to realise and ``guaranteed_interval_s`` the cycle that
    holds in the worst case (``None`` for both when ``strategy == "none"``; ``infeasibility`` then says
    which condition fails and by how much). The individual laws are attached for inspection.
    """

    strategy: Strategy
    feasible: bool
    reason: str
    offset_m: float | None
    guaranteed_interval_s: float | None
    min_cycle_s: float
    optimal: OptimalLaw
    conservative: ConservativeLaw
    relaxed: RelaxedLaw
    left_boundary: LeftBoundaryLaw
    infeasibility: Infeasibility | None = None

    def to_dict(self) -> dict[str, Any]:
        inf = self.infeasibility
        return {
            "strategy": self.strategy,
            "feasible": self.feasible,
            "reason": self.reason,
            "offset_m": self.offset_m,
            "guaranteed_interval_days": (
                None if self.guaranteed_interval_s is None else _days(self.guaranteed_interval_s)
            ),
            "min_cycle_days": _days(self.min_cycle_s),
            "optimal": self.optimal.to_dict(),
            "conservative": self.conservative.to_dict(),
            "relaxed": self.relaxed.to_dict(),
            "left_boundary": self.left_boundary.to_dict(),
            "infeasibility": None
            if inf is None
            else {
                "constraint": inf.constraint,
                "epoch_s": inf.epoch_s,
                "shortfall_days": _num(inf.shortfall / SECONDS_PER_DAY),
                "message": inf.message,
            },
        }


def select_strategy(
    decay_rate_mps: float,
    deadband_m: float,
    xi: float,
    epsilon_m: float,
    a_ref_m: float,
    min_cycle_s: float,
    *,
    at_left_boundary: bool = False,
) -> Selection:
    """Choose the maneuver law as Kuga et al. argue.

    1. ξ = ε = 0: the optimal law (Eqs 11, 12), if Δt ≥ ``min_cycle_s``.
    2. The conservative law (Eq 18) if it is not degenerate and Δt_min ≥ ``min_cycle_s``: only
       altitude-raising maneuvers at the right boundary, track guaranteed inside the dead-band.
    3. Otherwise the relaxed law, which "avoids abnormally short maneuver cycles" at the price of
       occasional left-boundary (altitude-decreasing) maneuvers. Its guaranteed cycle is
       ``min(Δt_r, Δt_L,min) = Δt_L,min`` (Eq 44), which must be ≥ ``min_cycle_s``.
    4. ``at_left_boundary=True`` asks for the law when the track has reached the left boundary (as it
       may under the relaxed law): the left-boundary law δa_L = −ε (Eq 40), cycle ≥ Δt_L,min.

    When nothing guarantees ``min_cycle_s`` the result has ``strategy == "none"``, ``feasible=False``
    and an :class:`~planner.plan.Infeasibility` naming the failing condition and the shortfall (s).
    Bad input raises :class:`models.errors.InputError`.
    """
    opt = optimal(decay_rate_mps, deadband_m, a_ref_m)
    cons = conservative(decay_rate_mps, deadband_m, xi, epsilon_m, a_ref_m)
    lb = left_boundary(decay_rate_mps, deadband_m, xi, epsilon_m, a_ref_m)
    rel = relaxed(decay_rate_mps, deadband_m, xi, epsilon_m, a_ref_m)
    min_cycle = _real("min_cycle_s", min_cycle_s)
    if min_cycle < 0.0:
        raise InputError(f"min_cycle_s = {min_cycle!r} s is outside the allowed range [0, inf) s")
    if not isinstance(at_left_boundary, bool):
        raise InputError(f"at_left_boundary = {at_left_boundary!r} must be a bool (True or False)")
    day = SECONDS_PER_DAY

    def chosen(strategy: Strategy, offset: float, interval: float, reason: str) -> Selection:
        return Selection(
            strategy=strategy,
            feasible=True,
            reason=reason,
            offset_m=offset,
            guaranteed_interval_s=interval,
            min_cycle_s=min_cycle,
            optimal=opt,
            conservative=cons,
            relaxed=rel,
            left_boundary=lb,
        )

    def none(constraint: str, best: float, message: str) -> Selection:
        infeas = Infeasibility(
            constraint=constraint,
            epoch_s=0.0,
            shortfall=max(0.0, min_cycle - best),
            unit="s",
            message=message,
        )
        return Selection(
            strategy="none",
            feasible=False,
            reason="no feasible strategy: " + message,
            offset_m=None,
            guaranteed_interval_s=None,
            min_cycle_s=min_cycle,
            optimal=opt,
            conservative=cons,
            relaxed=rel,
            left_boundary=lb,
            infeasibility=infeas,
        )

    if at_left_boundary:
        if lb.min_interval_s >= min_cycle:
            return chosen(
                "left-boundary",
                lb.offset_m,
                lb.min_interval_s,
                f"track at the left boundary: lower a by ε (δa_L = {lb.offset_m:.3f} m, Eq 40); the track "
                f"crosses back to the right boundary in [{lb.min_interval_s / day:.2f}, "
                f"{lb.max_interval_s / day:.2f}] days (Eqs 42, 43)",
            )
        return none(
            "left_boundary_min_cycle",
            lb.min_interval_s,
            f"left-boundary cycle Δt_L,min = {lb.min_interval_s / day:.3f} days < min_cycle "
            f"{min_cycle / day:.3f} days (Eq 42)",
        )

    if cons.xi == 0.0 and cons.epsilon_m == 0.0:
        if opt.interval_s >= min_cycle:
            return chosen(
                "optimal",
                opt.offset_m,
                opt.interval_s,
                f"exact decay prediction and maneuver execution (ξ = ε = 0): optimal offset "
                f"δa0 = {opt.offset_m:.3f} m, cycle Δt = {opt.interval_s / day:.2f} days (Eqs 11, 12)",
            )
        return none(
            "optimal_cycle",
            opt.interval_s,
            f"optimal cycle Δt = {opt.interval_s / day:.3f} days < min_cycle {min_cycle / day:.3f} days "
            "(Eq 12): the dead-band is too narrow for this decay rate",
        )

    if not cons.degenerate and cons.min_interval_s >= min_cycle:
        return chosen(
            "conservative",
            cons.offset_m,
            cons.min_interval_s,
            f"conservative offset δa_c = {cons.offset_m:.3f} m keeps the track inside the dead-band in "
            f"the worst case with only right-boundary maneuvers; cycle in [{cons.min_interval_s / day:.2f}, "
            f"{cons.max_interval_s / day:.2f}] days ≥ min_cycle (Eqs 18-20)",
        )

    why_not_conservative = (
        cons.note
        if cons.degenerate
        else f"conservative Δt_min = {cons.min_interval_s / day:.3f} days < min_cycle"
    )
    if not rel.relaxes_conservative:
        return none(
            "conservative_min_cycle",
            cons.min_interval_s,
            f"{why_not_conservative} {min_cycle / day:.3f} days, and no relaxation helps "
            f"(Δt_min ≥ Δt_L,max = {lb.max_interval_s / day:.3f} days)",
        )
    guaranteed = min(rel.interval_s, lb.min_interval_s)
    if guaranteed >= min_cycle:
        return chosen(
            "relaxed",
            rel.offset_m,
            guaranteed,
            f"{why_not_conservative}; relaxed offset δa_r = {rel.offset_m:.3f} m guarantees "
            f"Δt_r = {rel.interval_s / day:.2f} days, and a left-boundary maneuver "
            f"δa_L = {lb.offset_m:.3f} m "
            f"if the track reaches the left boundary guarantees Δt_L,min = {lb.min_interval_s / day:.2f} "
            "days (Eq 44: the binding one)",
        )
    if rel.interval_s < min_cycle:
        constraint, what = "relaxed_min_cycle", f"relaxed Δt_r = {rel.interval_s / day:.3f} days"
    else:
        constraint = "left_boundary_min_cycle"
        what = f"left-boundary Δt_L,min = {lb.min_interval_s / day:.3f} days"
    return none(
        constraint,
        max(guaranteed, cons.min_interval_s),
        f"{why_not_conservative}; {what} < min_cycle {min_cycle / day:.3f} days "
        f"(no relaxed cycle exceeds Δt_inf = ΔL/(2Kε) = {_fmt_days(rel.infinite_limit_s)})",
    )


def _fmt_days(seconds: float) -> str:
    return f"{seconds / SECONDS_PER_DAY:.3f} days" if math.isfinite(seconds) else "unbounded"
