"""Truth propagator: Cowell integration (scipy's DOP853) of the numba force model in models/forces.py.

Impulsive maneuvers are applied in RTN at exact epochs by stopping and restarting the integrator;
the mass (and with it the ballistic coefficient) is booked at each burn from the rocket equation.
The force model is configurable so the same code runs the full model or, for cross-checks with
other tools, e.g. J2 + exponential atmosphere only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np
from scipy.integrate import DOP853

from models import forces as F
from models.constants import (
    AU,
    FLATTENING,
    MU_EARTH,
    MU_MOON,
    MU_SUN,
    OMEGA_EARTH,
    R_EARTH,
    SOLAR_PRESSURE_1AU,
    ZONALS,
)
from models.errors import InputError
from models.satellite import Satellite, propellant_for_dv

TT_MINUS_UTC_S = 69.184  # s, TAI-UTC = 37 s since 2017 (IERS Bulletin C) + 32.184 s
DRAG_MODELS = ("msis", "msis00", "exponential", "none")


@dataclass(frozen=True)
class ForceModel:
    zonal_degree: int = 6
    drag: str = "msis"  # msis = NRLMSIS 2.1, msis00 = NRLMSISE-00, exponential (Vallado), none
    third_body: bool = True
    srp: bool = False

    def __post_init__(self) -> None:
        if not 0 <= self.zonal_degree <= 6 or self.zonal_degree == 1:
            raise InputError(f"force_model.zonal_degree: {self.zonal_degree} is outside 0, 2..6")
        if self.drag not in DRAG_MODELS:
            raise InputError(f"force_model.drag: '{self.drag}' is not one of {', '.join(DRAG_MODELS)}")

    def describe(self) -> str:
        parts = [f"zonal J2..J{self.zonal_degree}" if self.zonal_degree >= 2 else "point mass"]
        parts.append({"msis": "drag NRLMSIS 2.1", "msis00": "drag NRLMSISE-00",
                      "exponential": "drag exponential (Vallado)", "none": "no drag"}[self.drag])
        if self.third_body:
            parts.append("Sun+Moon")
        if self.srp:
            parts.append("SRP")
        return ", ".join(parts)


def julian_date(t: datetime) -> float:
    if t.tzinfo is None:
        raise InputError(f"epoch: {t.isoformat()} must be timezone-aware UTC")
    j2000 = datetime(2000, 1, 1, 12, tzinfo=UTC)
    return 2451545.0 + (t - j2000).total_seconds() / 86400.0


def rtn_basis(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rows: radial, transverse (along-track), normal unit vectors."""
    rh = r / np.linalg.norm(r)
    h = np.cross(r, v)
    nh = h / np.linalg.norm(h)
    return np.array([rh, np.cross(nh, rh), nh])


@dataclass
class DensitySource:
    """Arrays the compiled force model reads for drag."""

    logrho: np.ndarray
    expo: np.ndarray
    table_t0_s: float = 0.0
    du: float = 1.0
    alt0_m: float = 0.0
    dalt_m: float = 1.0
    provenance: dict[str, object] = field(default_factory=dict)


def vallado_exponential_table() -> np.ndarray:
    from models.atmosphere import EXPONENTIAL_TABLE_SI

    return np.ascontiguousarray(EXPONENTIAL_TABLE_SI, dtype=float)


@dataclass
class Burn:
    """An impulsive burn: time (s since epoch) and delta-v in RTN (m/s)."""

    t_s: float
    dv_rtn_mps: np.ndarray


class TruthPropagator:
    def __init__(
        self,
        force_model: ForceModel,
        satellite: Satellite,
        epoch: datetime,
        density: DensitySource | None = None,
        rtol: float = 1e-10,
        atol: float = 1e-4,
    ) -> None:
        self.force_model = force_model
        self.satellite = satellite
        self.epoch = epoch
        self.rtol, self.atol = rtol, atol
        if force_model.drag in ("msis", "msis00") and density is None:
            raise InputError("density: an NRLMSIS drag model needs a density table (build_density_source)")
        self.density = density or DensitySource(np.zeros((1, 2, 2)), vallado_exponential_table())
        p = np.zeros(F.N_PARAMS)
        p[F.P_MU], p[F.P_RE], p[F.P_NMAX] = MU_EARTH, R_EARTH, max(force_model.zonal_degree, 1)
        for n, jn in enumerate(ZONALS):
            p[F.P_J0 + n] = jn if n <= force_model.zonal_degree else 0.0
        p[F.P_DRAG] = {"msis": F.DRAG_TABLE, "msis00": F.DRAG_TABLE, "exponential": F.DRAG_EXPONENTIAL,
                       "none": F.DRAG_NONE}[force_model.drag]
        p[F.P_B] = satellite.ballistic_m2_per_kg
        p[F.P_OMEGA], p[F.P_FLAT] = OMEGA_EARTH, FLATTENING
        p[F.P_THIRD] = 1.0 if force_model.third_body else 0.0
        p[F.P_SRP] = 1.0 if force_model.srp else 0.0
        p[F.P_CRAM] = satellite.cr * satellite.srp_area_m2 / satellite.mass_kg
        p[F.P_JD0] = julian_date(epoch) + TT_MINUS_UTC_S / 86400.0
        p[F.P_MUS], p[F.P_MUM], p[F.P_AU], p[F.P_PSRP] = MU_SUN, MU_MOON, AU, SOLAR_PRESSURE_1AU
        p[F.P_TAB_T0], p[F.P_DU] = self.density.table_t0_s, self.density.du
        p[F.P_ALT0], p[F.P_DALT] = self.density.alt0_m, self.density.dalt_m
        self.params = p

    def stepper(self, y0: np.ndarray, t0_s: float = 0.0, mass_kg: float | None = None) -> Stepper:
        return Stepper(self, np.asarray(y0, dtype=float), t0_s, mass_kg or self.satellite.mass_kg)

    def propagate(
        self, y0: np.ndarray, t_eval_s: np.ndarray, burns: Sequence[Burn] = ()
    ) -> tuple[np.ndarray, np.ndarray]:
        """States (len(t_eval), 6) at increasing times >= 0; burns applied at their exact epochs.

        Returns (states, mass_kg at each time)."""
        t_eval = np.asarray(t_eval_s, dtype=float)
        if t_eval.size and (np.any(np.diff(t_eval) < 0) or t_eval[0] < 0):
            raise InputError("t_eval_s: times must be non-negative and increasing")
        st = self.stepper(y0, 0.0)
        out = np.empty((t_eval.size, 6))
        mass = np.empty(t_eval.size)
        pending = sorted(burns, key=lambda b: b.t_s)
        j = 0
        for b in pending:
            k = int(np.searchsorted(t_eval, b.t_s, side="left"))
            if k > j:
                out[j:k] = st.states_at(t_eval[j:k])
                mass[j:k] = st.mass_kg
                j = k
            st.advance_to(b.t_s)
            st.apply_impulse(b.dv_rtn_mps)
        if j < t_eval.size:
            out[j:] = st.states_at(t_eval[j:])
            mass[j:] = st.mass_kg
        return out, mass


class Stepper:
    """Step-by-step integration with dense output, for closed loops that decide burns on the fly."""

    def __init__(self, prop: TruthPropagator, y0: np.ndarray, t0: float, mass_kg: float) -> None:
        self.prop = prop
        self.p = prop.params.copy()
        self.mass_kg = mass_kg
        self.propellant_used_kg = 0.0
        self._set_mass(mass_kg)
        self.n_steps = 0
        self._restart(t0, y0)

    def _set_mass(self, mass_kg: float) -> None:
        sat = self.prop.satellite
        self.mass_kg = mass_kg
        self.p[F.P_B] = sat.cd * sat.drag_area_m2 / mass_kg
        self.p[F.P_CRAM] = sat.cr * sat.srp_area_m2 / mass_kg

    def _restart(self, t: float, y: np.ndarray) -> None:
        p, logrho, expo = self.p, self.prop.density.logrho, self.prop.density.expo

        def fun(tt: float, yy: np.ndarray) -> np.ndarray:
            return F.rhs(tt, yy, p, logrho, expo)

        self._solver = DOP853(fun, t, y, t_bound=np.inf, rtol=self.prop.rtol, atol=self.prop.atol)
        self._t_prev = t
        self._dense: Any = None
        self.t, self.y = t, y.copy()

    def _step(self) -> None:
        s = self._solver
        self._t_prev = s.t
        message = s.step()
        if s.status == "failed":
            raise RuntimeError(f"truth integration failed at t = {s.t:.1f} s: {message}")
        self._dense = None
        self.n_steps += 1
        self.t, self.y = s.t, s.y

    def states_at(self, times: np.ndarray) -> np.ndarray:
        """States at increasing times >= the time of the last restart (advances the integrator)."""
        out = np.empty((len(times), 6))
        for k, t in enumerate(times):
            while self._solver.t < t:
                self._step()
            if t == self._solver.t:
                out[k] = self._solver.y
            else:
                dense = self._dense or self._solver.dense_output()
                self._dense = dense
                out[k] = dense(t)
        return out

    def advance_to(self, t: float) -> np.ndarray:
        """Move the state to exactly t (dense output inside the last step, then restart there)."""
        y = np.asarray(self.states_at(np.array([t]))[0])
        self._restart(t, y)
        return y

    def apply_impulse(self, dv_rtn_mps: np.ndarray) -> float:
        """Apply an impulsive RTN delta-v at the current time; returns the propellant burnt (kg)."""
        dv_rtn = np.asarray(dv_rtn_mps, dtype=float)
        if not np.all(np.isfinite(dv_rtn)):
            raise InputError(f"dv_rtn_mps: {dv_rtn} must be finite")
        y = self.y.copy()
        y[3:] += rtn_basis(y[:3], y[3:]).T @ dv_rtn
        dm = propellant_for_dv(self.mass_kg, float(np.linalg.norm(dv_rtn)), self.prop.satellite.isp_s)
        self.propellant_used_kg += dm
        self._set_mass(self.mass_kg - dm)
        self._restart(self.t, y)
        return dm


def orbit_average(t_s: np.ndarray, x: np.ndarray, period_s: float) -> np.ndarray:
    """Centred running mean of x over exactly one period (numerical averaging of short-period terms).

    Integral of the trapezoid-interpolated series between t - T/2 and t + T/2; the window is shifted
    inside the series at both ends (one-sided there); a quadratic trend is removed first so secular
    angles (RAAN, u) and the near-parabolic drift D are not biased by the one-sided windows."""
    t = np.asarray(t_s, dtype=float)
    trend = np.polyfit(t - t[0], x, 2)
    x = np.asarray(x, dtype=float) - np.polyval(trend, t - t[0])
    c = np.concatenate(([0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t))))
    if t[-1] - t[0] < period_s:
        raise InputError(f"orbit_average: series spans {t[-1] - t[0]:.0f} s, less than one period {period_s:.0f} s")
    lo = np.clip(t - period_s / 2, t[0], t[-1] - period_s)
    return (np.interp(lo + period_s, t, c) - np.interp(lo, t, c)) / period_s + np.polyval(trend, t - t[0])


def nodal_period_s(a_m: float) -> float:
    return 2 * math.pi * math.sqrt(a_m**3 / MU_EARTH)
