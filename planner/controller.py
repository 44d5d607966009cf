"""The controller interface the closed-loop simulator drives (analytics/closed_loop.py).

A controller sees only navigation estimates (never the truth) and answers with maneuver commands.
Every law (Galski's autonomous procedure, the constant-amplitude law, Kuga's re-planned schedule,
the receding-horizon NLP) implements it, so the simulator treats all strategies alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)
class Observation:
    """One navigation estimate handed to the controller (every Delta t_C)."""

    t_s: float  # seconds since the simulation epoch
    drift_m: float  # raw Galski D (Eq 1) computed from the estimate's osculating RAAN and u
    drift_sigma_m: float  # 1-sigma uncertainty of drift_m from the navigator covariance
    a_m: float  # osculating semi-major axis of the estimate
    ex: float  # osculating e cos w
    ey: float  # osculating e sin w
    u_rad: float  # mean argument of latitude of the estimate


@dataclass(frozen=True)
class ManeuverCommand:
    """Requested change of mean elements; the simulator realises it (tangential burn(s))."""

    t_s: float
    delta_a_m: float
    delta_ex: float = 0.0
    delta_ey: float = 0.0
    reason: str = ""


class Controller(Protocol):
    name: str

    def observe(self, obs: Observation) -> ManeuverCommand | None:
        """Process one observation; return a command to execute now, or None."""
        ...

    def notify_executed(self, cmd: ManeuverCommand, t_s: float) -> None:
        """Called by the simulator after it executed ``cmd`` at ``t_s`` (restart smoothing, lockout)."""
        ...
