"""The one Plan / Maneuver vocabulary every strategy returns (analytic, autonomous, NLP, MILP)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any


class PlanStatus(StrEnum):
    """One status vocabulary, mapped from every backend (cvxpy-style)."""

    OPTIMAL = "optimal"
    DEGRADED = "degraded"  # a usable plan, but not proven optimal (e.g. fallback, acceptable level)
    INFEASIBLE = "infeasible"
    LIMIT = "limit"  # iteration / time limit
    NUMERICAL = "numerical"
    INVALID_INPUT = "invalid-input"
    UNVERIFIED = "unverified"  # the planner's solution, but its truth verification failed (where, by how much)


@dataclass(frozen=True)
class Maneuver:
    """One in-plane correction: a change of mean (a, e_x, e_y) realised by one or two tangential burns.

    ``epoch_s`` is seconds since the plan epoch. ``u1_rad``/``u2_rad`` are the arguments of latitude of
    the two burns (Kuga Eqs 46-53); a single tangential burn has ``dv2_mps == 0``.
    """

    epoch_s: float
    delta_a_m: float
    delta_ex: float = 0.0
    delta_ey: float = 0.0
    dv1_mps: float = 0.0
    dv2_mps: float = 0.0
    u1_rad: float = 0.0
    u2_rad: float = 0.0
    propellant_kg: float = 0.0
    reason: str = ""

    @property
    def total_dv_mps(self) -> float:
        return abs(self.dv1_mps) + abs(self.dv2_mps)


@dataclass(frozen=True)
class Infeasibility:
    """Why a request cannot be met: which constraint, when, and by how much (physical units)."""

    constraint: str
    epoch_s: float
    shortfall: float
    unit: str
    message: str


@dataclass(frozen=True)
class Plan:
    strategy: str
    status: PlanStatus
    horizon_s: float
    maneuvers: tuple[Maneuver, ...] = ()
    message: str = ""
    infeasibility: Infeasibility | None = None
    count_lower_bound: int | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    diagnostics: dict[str, Any] = field(default_factory=dict)

    @property
    def maneuver_count(self) -> int:
        return len(self.maneuvers)

    @property
    def total_delta_a_m(self) -> float:
        return float(sum(m.delta_a_m for m in self.maneuvers))

    @property
    def total_dv_mps(self) -> float:
        return float(sum(m.total_dv_mps for m in self.maneuvers))

    @property
    def propellant_kg(self) -> float:
        return float(sum(m.propellant_kg for m in self.maneuvers))

    @property
    def count_gap(self) -> int | None:
        if self.count_lower_bound is None:
            return None
        return self.maneuver_count - self.count_lower_bound
