"""Truth propagator: Cowell integration (Dormand-Prince 8(5,3)) of the numba force model in models/forces.py.

Two integrators of the same method and error control (``TruthPropagator(integrator=...)``):
  * ``cyrk`` (default): CyRK's compiled C++ DOP853 calling the force model as a numba C callback, so
    no Python runs per step (~4 us a step for J2 + drag, against ~50 us for scipy and ~24 us for
    Orekit's Java DOP853: benchmarks/results/orekit.md);
  * ``dop853``: scipy.integrate.DOP853 stepped from Python (the original integrator, kept as the
    cross-check; tests/models/test_integrator_cyrk.py holds the two to a few mm over 2 days).

Impulsive maneuvers are applied in RTN at exact epochs by stopping and restarting the integrator;
the mass (and with it the ballistic coefficient) is booked at each burn from the rocket equation.
The force model is configurable so the same code runs the full model or, for cross-checks with
other tools, e.g. J2 + exponential atmosphere only.
"""

from __future__ import annotations

import ctypes
import functools
import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numba
import numba.extending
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
from models.timescale import tt_minus_utc_s

DRAG_MODELS = ("msis", "msis00", "exponential", "none")
# dop853: scipy.integrate.DOP853 stepped from Python; cyrk: CyRK's compiled DOP853 (same method)
INTEGRATORS = ("dop853", "cyrk")
DEFAULT_INTEGRATOR = "cyrk"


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
        integrator: str = DEFAULT_INTEGRATOR,
    ) -> None:
        self.force_model = force_model
        self.satellite = satellite
        self.epoch = epoch
        self.rtol, self.atol = rtol, atol
        if integrator not in INTEGRATORS:
            raise InputError(f"integrator: '{integrator}' is not one of {', '.join(INTEGRATORS)}")
        self.integrator = integrator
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
        p[F.P_JD0] = julian_date(epoch) + tt_minus_utc_s(epoch) / 86400.0  # TT: leap seconds of the epoch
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
    """Step-by-step integration with dense output, for closed loops that decide burns on the fly.

    ``t`` and ``y``: for ``dop853`` the integrator's own last step end (at or past the last sample
    asked for); for ``cyrk`` the last time asked for (states_at, advance_to) and its state. Either
    way advance_to(t) puts both exactly at t, and apply_impulse acts there."""

    def __init__(self, prop: TruthPropagator, y0: np.ndarray, t0: float, mass_kg: float) -> None:
        self.prop = prop
        self.p = prop.params.copy()
        self.mass_kg = mass_kg
        self.propellant_used_kg = 0.0
        self._set_mass(mass_kg)
        self._backend: _ScipyDop853 | _CyrkDop853 = (
            _CyrkDop853(prop) if prop.integrator == "cyrk" else _ScipyDop853(prop))
        self._restart(t0, y0)

    @property
    def n_steps(self) -> int:
        """Integrator steps taken so far (cyrk: including the rest of the current segment)."""
        return self._backend.n_steps

    def _set_mass(self, mass_kg: float) -> None:
        sat = self.prop.satellite
        self.mass_kg = mass_kg
        self.p[F.P_B] = sat.cd * sat.drag_area_m2 / mass_kg
        self.p[F.P_CRAM] = sat.cr * sat.srp_area_m2 / mass_kg

    def _restart(self, t: float, y: np.ndarray) -> None:
        self._backend.restart(t, np.asarray(y, dtype=float), self.p)
        self.t, self.y = self._backend.t, self._backend.y

    @property
    def dense_until_s(self) -> float:
        """The latest time :meth:`states_at` answers from the dense output already computed, without
        advancing the integrator (``cyrk``: the end of the current solve; ``dop853``: of the last step).
        Samples up to it may be taken ahead of time: a later :meth:`advance_to` anywhere after the last
        restart still works, and the states do not depend on how the samples are grouped."""
        return self._backend.dense_until_s

    def states_at(self, times: np.ndarray) -> np.ndarray:
        """States at increasing times >= the time of the last restart (advances the integrator)."""
        out = self._backend.states_at(np.asarray(times, dtype=float))
        self.t, self.y = self._backend.t, self._backend.y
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


class _ScipyDop853:
    """scipy.integrate.DOP853, one step at a time from Python (the original truth integrator)."""

    def __init__(self, prop: TruthPropagator) -> None:
        self.prop = prop
        self.n_steps = 0

    def restart(self, t: float, y: np.ndarray, p: np.ndarray) -> None:
        logrho, expo = self.prop.density.logrho, self.prop.density.expo

        def fun(tt: float, yy: np.ndarray) -> np.ndarray:
            return F.rhs(tt, yy, p, logrho, expo)

        self._solver = DOP853(fun, t, y, t_bound=np.inf, rtol=self.prop.rtol, atol=self.prop.atol)
        self._dense: Any = None
        self.t, self.y = t, y.copy()

    @property
    def dense_until_s(self) -> float:
        return float(self._solver.t)

    def _step(self) -> None:
        s = self._solver
        message = s.step()
        if s.status == "failed":
            raise RuntimeError(f"truth integration failed at t = {s.t:.1f} s: {message}")
        self._dense = None
        self.n_steps += 1
        self.t, self.y = s.t, s.y

    def states_at(self, times: np.ndarray) -> np.ndarray:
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


# --- CyRK: compiled DOP853 (C++) calling the numba force model as a C callback ----------------------

# s, length of the first compiled solve after a restart; each next one is twice as long, up to the cap
# (short first solves waste little when a burn restarts the integration; long ones restart seldom)
CYRK_SEGMENT_S = 3 * 3600.0
CYRK_SEGMENT_MAX_S = 86400.0
# args vector of the C callback: header, then the force parameters (p). The density arrays are not
# copied into it (CyRK copies args into every solve): their addresses and shapes are passed instead.
_A_NPAR, _A_LOGRHO, _A_ND, _A_NU, _A_NA, _A_EXPO, _A_NE, _A_P = 0, 1, 2, 3, 4, 5, 6, 7


_nbt: Any = numba.types
_carray: Any = numba.carray  # type: ignore[attr-defined]


def _f64_pointer_typer(typingctx: Any, address: Any) -> Any:
    """An int64 address as a double* (for numba.carray over an array the caller keeps alive)."""
    if not isinstance(address, _nbt.Integer):
        return None
    sig = _nbt.CPointer(_nbt.float64)(address)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen


_f64_pointer: Any = numba.extending.intrinsic(_f64_pointer_typer)


def _cyrk_rhs(dy: Any, t: float, y: Any, args: Any) -> None:
    """CyRK's diffeq signature void(double* dy, double t, double* y, double* args) around F.acceleration."""
    hdr = _carray(args, (_A_P,))
    npar = int(hdr[_A_NPAR])
    p = _carray(args, (_A_P + npar,))[_A_P:]
    logrho = _carray(_f64_pointer(np.int64(hdr[_A_LOGRHO])), (int(hdr[_A_ND]), int(hdr[_A_NU]), int(hdr[_A_NA])))
    expo = _carray(_f64_pointer(np.int64(hdr[_A_EXPO])), (int(hdr[_A_NE]), 3))
    yy = _carray(y, (6,))
    a = F.acceleration(t, yy, p, logrho, expo)
    d = _carray(dy, (6,))
    d[0], d[1], d[2] = yy[3], yy[4], yy[5]
    d[3], d[4], d[5] = a[0], a[1], a[2]


@functools.cache
def _cyrk_api() -> tuple[Any, int]:
    """(CyRK's C API module, address of the compiled diffeq); compiled (or loaded from numba's cache) on
    first use so that importing this module compiles nothing."""
    from CyRK.nb import numba_solver

    dbl_p = _nbt.CPointer(_nbt.float64)
    rhs: Any = numba.cfunc(_nbt.void(dbl_p, _nbt.float64, dbl_p, dbl_p), cache=True)(_cyrk_rhs)
    return numba_solver, int(rhs.address)


class _CyrkSolution:
    """One CyRK solve with dense output; the C++ result is freed when this object goes."""

    def __init__(self, api: Any, ptr: int) -> None:
        self.api, self.ptr = api, ptr
        self._finalizer = weakref.finalize(self, api.c_free, ptr)
        size = int(api.c_get_size(ptr))
        tp = api.c_get_t_ptr(ptr)
        yp = api.c_get_y_ptr(ptr)
        self.steps = int(api.c_get_steps(ptr))
        self.t = np.ctypeslib.as_array(tp, shape=(size,)).copy() if size else np.empty(0)
        # the last step is cut at the end of the solve: the next solve starts from the one before
        k = size - 2 if size >= 3 else size - 1
        self.t_last_full = float(self.t[k]) if size else math.nan
        self.y_last_full = np.ctypeslib.as_array(yp, shape=(size, 6))[k].copy() if size else np.empty(0)

    def success(self) -> bool:
        return bool(self.api.c_get_success(self.ptr))

    def message(self) -> str:
        buf = (ctypes.c_uint8 * 256)()
        self.api.c_get_msg_buf(self.ptr, ctypes.addressof(buf), 256)
        return bytes(buf).split(b"\0", 1)[0].decode(errors="replace")

    def __call__(self, times: np.ndarray) -> np.ndarray:
        t = np.ascontiguousarray(times, dtype=float)
        out = np.empty((t.size, 6))
        self.api.c_call_vec(self.ptr, t.ctypes.data, t.size, out.ctypes.data)
        return out


class _CyrkDop853:
    """CyRK's DOP853 (C++; the same Dormand-Prince 8(5,3) pair, error norm and step control as scipy's)
    in consecutive solves from each restart (CYRK_SEGMENT_S, doubling up to CYRK_SEGMENT_MAX_S), each
    kept with its dense output for the samples inside it. A solve's last step is cut at its end, so
    the next solve starts from the end of the last full step, with that step's size as its first
    step. The step sequence depends only on the restarts (burns, advance_to), not on how the samples
    are asked for; a solve may run up to CYRK_SEGMENT_MAX_S past the last sample (counted in
    n_steps)."""

    def __init__(self, prop: TruthPropagator) -> None:
        self.prop = prop
        self.n_steps = 0
        self.api, self.rhs_address = _cyrk_api()
        d = prop.density
        self._logrho = np.ascontiguousarray(d.logrho, dtype=float)  # kept alive: the callback reads them
        self._expo = np.ascontiguousarray(d.expo, dtype=float)
        self._rtol = np.array([prop.rtol])
        self._atol = np.array([prop.atol])

    def restart(self, t: float, y: np.ndarray, p: np.ndarray) -> None:
        hdr = np.zeros(_A_P)
        hdr[_A_NPAR] = p.size
        hdr[_A_LOGRHO], hdr[_A_EXPO] = self._logrho.ctypes.data, self._expo.ctypes.data
        hdr[_A_ND], hdr[_A_NU], hdr[_A_NA] = self._logrho.shape
        hdr[_A_NE] = self._expo.shape[0]
        self._args = np.ascontiguousarray(np.concatenate([hdr, p]))
        self._sol: _CyrkSolution | None = None
        self._seg_t0, self._seg_y0 = t, y.copy()
        self._seg_t1 = t
        self._h = 0.0  # 0: CyRK's initial step selection (as scipy's)
        self._seg_len = CYRK_SEGMENT_S
        self.t, self.y = t, y.copy()

    def _next_segment(self) -> None:
        if self._sol is not None:  # continue from the end of the last full step of the previous solve
            self._seg_t0, self._seg_y0 = self._seg_t1, self._sol.y_last_full
            self._seg_len = min(2.0 * self._seg_len, CYRK_SEGMENT_MAX_S)
        t0, y0 = self._seg_t0, np.ascontiguousarray(self._seg_y0, dtype=float)
        t1 = t0 + self._seg_len
        api = self.api
        ptr = api.c_numba_cysolve_ivp(
            self.rhs_address, t0, t1, y0.ctypes.data, 6, _CYRK_DOP853, 0, 0,
            self._args.ctypes.data, self._args.nbytes, 0, 2000, True, None, 0, None, None, 0,
            self._rtol.ctypes.data, 1, self._atol.ctypes.data, 1, math.inf, self._h, False)
        sol = _CyrkSolution(api, ptr)
        if not sol.success():
            raise RuntimeError(f"truth integration failed between t = {t0:.1f} s and {t1:.1f} s: {sol.message()}")
        self.n_steps += sol.steps
        self._sol, self._seg_t1 = sol, sol.t_last_full
        if sol.t.size >= 3:
            self._h = float(sol.t[-2] - sol.t[-3])

    @property
    def dense_until_s(self) -> float:
        return self._seg_t1 if self._sol is not None else self._seg_t0

    def states_at(self, times: np.ndarray) -> np.ndarray:
        n = len(times)
        out = np.empty((n, 6))
        if n and times[0] < self._seg_t0:
            raise InputError(f"times: {times[0]:.3f} s is before the last restart at {self._seg_t0:.3f} s")
        k = 0
        while k < n:
            while self._sol is None or times[k] > self._seg_t1:
                self._next_segment()
            assert self._sol is not None
            j = int(np.searchsorted(times, self._seg_t1, side="right"))
            out[k:j] = self._sol(times[k:j])
            out[k:j][times[k:j] == self._seg_t0] = self._seg_y0
            k = j
        if n:
            self.t, self.y = float(times[-1]), out[-1].copy()
        return out


_CYRK_DOP853 = 5  # CyRK's ODEMethod::DOP853 (CyRK.cy.cysolver_api.ODEMethod)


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
