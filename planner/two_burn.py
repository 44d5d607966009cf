"""Two tangential burns correcting (a, e_x, e_y) of a near-circular orbit: Kuga, Lopes & Rao (ISTS 1996)
Eqs 46-53, and the single tangential burn of Galski & Orlando Eq 14.

Gauss's equations for a tangential impulse ΔV at argument of latitude u on a near-circular orbit:
``Δa = 2aΔV/V``, ``Δe_x = 2(ΔV/V) cos u``, ``Δe_y = 2(ΔV/V) sin u``. Two burns (Eqs 46-48):

    Δa/(2a)  = ΔV1/V + ΔV2/V
    Δe_x/2   = (ΔV1/V) cos u1 + (ΔV2/V) cos u2
    Δe_y/2   = (ΔV1/V) sin u1 + (ΔV2/V) sin u2

Concrete optimal pair. Write ``α = Δa/(2a)``, ``E = |Δe|/2``, ``φ = atan2(Δe_y, Δe_x)`` and take the
burns half an orbit apart, ``u1 = φ``, ``u2 = φ + π`` (Δu = π). Eqs 47/48 become
``(ΔV1 − ΔV2)/V · (cos φ, sin φ) = E (cos φ, sin φ)``, so with Eq 46

    ΔV1 = V(α + E)/2,   ΔV2 = V(α − E)/2.

* Non-degenerate, ``S = α² − E² ≥ 0`` (Eq 49): both burns have the sign of α (ΔV1·ΔV2 ≥ 0) and
  ``|ΔV1| + |ΔV2| = V|α| = V|Δa|/(2a)`` (Eq 51) — the least any pair can cost, since
  ``|ΔV1| + |ΔV2| ≥ |ΔV1 + ΔV2|``.
* Degenerate, ``S < 0``: the burns have opposite signs and ``|ΔV1| + |ΔV2| = VE = V|Δe|/2`` (Eq 53),
  the least possible since ``|ΔV1| + |ΔV2| ≥ |ΔV1 e^{iu1} + ΔV2 e^{iu2}|``.

General optimum: ``|ΔV1| + |ΔV2| = V max(|Δa|/(2a), |Δe|/2)`` (DESIGN.md); eccentricity correction is
free while ``|Δe| ≤ |Δa|/a``. Propellant (rocket equation) lives in ``models/propulsion.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from models.errors import InputError
from planner.plan import Maneuver
from planner.validation import real as _real

__all__ = ["MAX_DELTA_A_FRACTION", "MAX_DELTA_E", "TwoBurn", "cost_dv_mps", "single_tangential", "two_burn"]

MAX_DELTA_E = 0.1  # -, |Δe| limit of the linearised (near-circular) Gauss equations
MAX_DELTA_A_FRACTION = 0.1  # -, |Δa|/a limit of the linearisation
_TWO_PI = 2.0 * math.pi


def _positive(name: str, value: object, unit: str) -> float:
    x = _real(name, value)
    if not x > 0.0:
        raise InputError(f"{name} = {x!r} {unit} is outside the allowed range (0, inf) {unit}")
    return x


def _check_delta_a(delta_a_m: object, a: float) -> float:
    da = _real("delta_a_m", delta_a_m)
    lim = MAX_DELTA_A_FRACTION * a
    if abs(da) > lim:
        raise InputError(
            f"delta_a_m = {da!r} m is outside the allowed range [-{lim:.1f}, {lim:.1f}] m "
            f"(|Δa| ≤ {MAX_DELTA_A_FRACTION:g} a for the linearised Gauss equations)"
        )
    return da


def _check_delta_e(delta_ex: object, delta_ey: object) -> tuple[float, float]:
    dex = _real("delta_ex", delta_ex)
    dey = _real("delta_ey", delta_ey)
    mag = math.hypot(dex, dey)
    if not mag < MAX_DELTA_E:
        raise InputError(
            f"|Δe| = hypot(delta_ex, delta_ey) = {mag!r} (delta_ex = {dex!r}, delta_ey = {dey!r}) is outside "
            f"the allowed range [0, {MAX_DELTA_E:g}) (near-circular linearisation)"
        )
    return dex, dey


def _wrap(angle: float) -> float:
    """Angle in [0, 2π) (``%`` alone returns 2π for tiny negative angles)."""
    r = angle % _TWO_PI
    return 0.0 if r >= _TWO_PI else r


@dataclass(frozen=True)
class TwoBurn:
    """A pair of tangential burns (Kuga Eqs 46-53).

    ``dv1_mps``/``dv2_mps`` signed tangential impulses (positive = along-track) at arguments of latitude
    ``u1_rad``/``u2_rad`` ∈ [0, 2π); ``total_dv_mps = |ΔV1| + |ΔV2|``; ``S`` is Eq 49 (dimensionless),
    ``degenerate`` is ``S < 0``. The requested corrections are kept in ``delta_a_m``, ``delta_ex``,
    ``delta_ey``.
    """

    dv1_mps: float
    dv2_mps: float
    u1_rad: float
    u2_rad: float
    total_dv_mps: float
    degenerate: bool
    S: float
    delta_a_m: float
    delta_ex: float
    delta_ey: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "dv1_mps": self.dv1_mps,
            "dv2_mps": self.dv2_mps,
            "u1_rad": self.u1_rad,
            "u2_rad": self.u2_rad,
            "total_dv_mps": self.total_dv_mps,
            "degenerate": self.degenerate,
            "S": self.S,
            "delta_a_m": self.delta_a_m,
            "delta_ex": self.delta_ex,
            "delta_ey": self.delta_ey,
        }

    def to_maneuver(self, epoch_s: float, reason: str = "") -> Maneuver:
        """The shared :class:`~planner.plan.Maneuver` (propellant left 0: see ``models/propulsion.py``)."""
        return Maneuver(
            epoch_s=_real("epoch_s", epoch_s),
            delta_a_m=self.delta_a_m,
            delta_ex=self.delta_ex,
            delta_ey=self.delta_ey,
            dv1_mps=self.dv1_mps,
            dv2_mps=self.dv2_mps,
            u1_rad=self.u1_rad,
            u2_rad=self.u2_rad,
            reason=reason,
        )


def two_burn(delta_a_m: float, delta_ex: float, delta_ey: float, a_m: float, v_mps: float) -> TwoBurn:
    """Minimum-ΔV pair of tangential burns realising (Δa, Δe_x, Δe_y) exactly (Eqs 46-48).

    Burns at ``u1 = atan2(Δe_y, Δe_x)`` and ``u2 = u1 + π`` with ``ΔV1 = V(α + E)/2``,
    ``ΔV2 = V(α − E)/2`` (module docstring); ``|ΔV1| + |ΔV2| = V max(|α|, E)``: Eq 51 when S ≥ 0,
    Eq 53 when S < 0. For Δe = 0 the two burns are equal, half an orbit apart (u1 = 0, u2 = π).
    """
    a = _positive("a_m", a_m, "m")
    v = _positive("v_mps", v_mps, "m/s")
    da = _check_delta_a(delta_a_m, a)
    dex, dey = _check_delta_e(delta_ex, delta_ey)
    alpha = da / (2.0 * a)
    e_half = 0.5 * math.hypot(dex, dey)
    s = alpha * alpha - e_half * e_half  # Eq 49
    u1 = _wrap(math.atan2(dey, dex)) if e_half > 0.0 else 0.0
    u2 = _wrap(u1 + math.pi)
    dv1 = 0.5 * v * (alpha + e_half)
    dv2 = 0.5 * v * (alpha - e_half)
    return TwoBurn(
        dv1_mps=dv1,
        dv2_mps=dv2,
        u1_rad=u1,
        u2_rad=u2,
        total_dv_mps=abs(dv1) + abs(dv2),
        # compared unsquared: alpha^2 and E^2 underflow to 0 for |Δa| ~ 1e-155 m (found by hypothesis)
        degenerate=abs(alpha) < e_half,
        S=s,
        delta_a_m=da,
        delta_ex=dex,
        delta_ey=dey,
    )


def single_tangential(delta_a_m: float, a_m: float, v_mps: float) -> float:
    """Signed tangential ΔV [m/s] of one burn changing a by Δa: ``ΔV_T = V Δa/(2a)`` (Galski Eq 14).

    It also changes the eccentricity vector by ``|Δa|/a`` along the burn's argument of latitude.
    """
    a = _positive("a_m", a_m, "m")
    v = _positive("v_mps", v_mps, "m/s")
    da = _check_delta_a(delta_a_m, a)
    return v * da / (2.0 * a)


def cost_dv_mps(delta_a_m: float, delta_ex: float, delta_ey: float, a_m: float, v_mps: float) -> float:
    """General two-burn optimum ``|ΔV1| + |ΔV2| = V max(|Δa|/(2a), |Δe|/2)`` [m/s] (Eqs 51, 53)."""
    a = _positive("a_m", a_m, "m")
    v = _positive("v_mps", v_mps, "m/s")
    da = _check_delta_a(delta_a_m, a)
    dex, dey = _check_delta_e(delta_ex, delta_ey)
    return v * max(abs(da) / (2.0 * a), 0.5 * math.hypot(dex, dey))
